"""The policy node's core, without ROS: chunks in, one checked command per control step out.

Per control step: with no measurement of the rig there is no command at all; before the first
chunk of an episode, and while the server is stale (no chunk for ``server_timeout`` seconds), the
rig holds the position measured when the hold began; otherwise the temporal ensemble's action
(:mod:`hato_policy.ensemble`) goes through the output guards (:mod:`hato_policy.safety`: speed,
distance from the measured joints, each arm's optional Cartesian safety box). Chunks that fail the
checks are refused and counted, and never reach the ensemble.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from hato_teleop.safety_box import SafetyBox

from hato import rig
from hato_policy.ensemble import TemporalEnsemble
from hato_policy.observation import inpaint_prefix_length
from hato_policy.safety import ActionGuard, Limits, check_chunk

# Why a step commands what it commands.
EXECUTING, REPEATING = "executing", "repeating"
WAITING, STALE, NO_STATE = "holding: no chunk yet", "holding: server stale", "no rig state"
# Round trips the status carries, newest last: more than a 1 s status period's chunks at 10 Hz.
ROUND_TRIPS_KEPT = 40
LATENCY_WINDOW = 10  # latency_s: the median round trip of the last 10 chunks
# An episode's steps start at a multiple of this: the server seeds a chunk's noise with its
# observation's step, so the same episode draws the same noise however long the node ran before.
EPISODE_STEPS = 1_000_000


@dataclass
class Tick:
    step: int
    command: np.ndarray | None  # (24,) checked command, None: send nothing
    state: str
    predictions: int = 0


@dataclass
class ControlCounters:
    chunks: int = 0
    refused: int = 0
    ignored: int = 0  # from a previous episode, or too late to be used
    holds: int = 0  # steps spent holding
    last_refusal: str = ""


@dataclass(frozen=True)
class LockstepDelay:
    """On the lockstep clock, how many control steps after its observation a chunk is used.

    The modelled inference time of a machine or a network, independent of how fast this one
    runs: a fixed ``steps``, or one of ``samples`` per observation (measured round trips turned
    into steps by :func:`delay_steps`), drawn from the episode's seed and the step so that a
    rerun of the same seeds sees the same delays.
    """

    steps: int = 1
    samples: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if int(self.steps) < 1:
            raise ValueError(f"a lockstep delay is at least 1 control step, got {self.steps}")
        bad = [d for d in self.samples if int(d) < 1]
        if bad:
            raise ValueError(f"sampled lockstep delays must be at least 1 step, got {bad}")

    def for_observation(self, episode_seed: int, step: int) -> int:
        """The delay of the chunk answering the observation of ``step`` (steps since the
        episode began) in the episode of ``episode_seed``."""
        if not self.samples:
            return int(self.steps)
        rng = np.random.default_rng([int(episode_seed) & 0xFFFFFFFF, max(int(step), 0)])
        return int(self.samples[int(rng.integers(len(self.samples)))])


def delay_steps(round_trips_s: list[float], rate_hz: float = rig.CONTROL_RATE_HZ) -> list[int]:
    """Measured round trips (s) as lockstep delays: a chunk that arrives within a control
    period is used at the next step (1), one that takes 1.2 periods at the second (2), ..."""
    out = []
    for rt in round_trips_s:
        if not (math.isfinite(rt) and rt >= 0):
            raise ValueError(f"a round trip must be a finite number of seconds >= 0, got {rt}")
        out.append(max(1, math.ceil(rt * rate_hz - 1e-9)))
    return out


class PolicyController:
    """Call :meth:`on_chunk` for every chunk and :meth:`tick` once per control period."""

    def __init__(self, aggregate: str = "mean", horizon: int = 16,
                 rate_hz: float = rig.CONTROL_RATE_HZ, limits: Limits | None = None,
                 server_timeout: float = 1.0, exp_k: float = 0.01,
                 open_loop_steps: int | None = None, inpaint_extra: int = 1,
                 safety_boxes: Mapping[str, SafetyBox | None] | None = None,
                 blend_steps: int = 0):
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"control rate must be positive, got {rate_hz}")
        if not (math.isfinite(server_timeout) and server_timeout > 0):
            raise ValueError(f"server_timeout must be positive, got {server_timeout}")
        self.aggregate = aggregate
        self.rate_hz = float(rate_hz)
        self.period = 1.0 / self.rate_hz
        self.limits = limits = limits or Limits()
        self.server_timeout = float(server_timeout)
        self.inpaint_extra = int(inpaint_extra)
        self.ensemble = TemporalEnsemble(aggregate, horizon, rig.ACTION_DIM, exp_k,
                                         open_loop_steps, blend_steps=blend_steps)
        self.guard = ActionGuard(limits, self.period, safety_boxes)
        self.counters = ControlCounters()
        self.step = -1
        self.episode_start = 0
        self.last_chunk_time = -math.inf
        self._hold: np.ndarray | None = None  # the command held since the hold began
        self._sent: dict[int, float] = {}  # step -> when its observation was sent
        self._in_flight: tuple[int, float] | None = None  # (step, sent) not answered yet
        self.round_trips_total = 0  # every chunk's round trip counted since the start
        self.round_trips_recent: deque[float] = deque(maxlen=ROUND_TRIPS_KEPT)

    @property
    def horizon(self) -> int:
        return self.ensemble.horizon

    def set_horizon(self, horizon: int, aggregate: str | None = None) -> None:
        """The server's checkpoint has another horizon (or execution mode): start over with
        it."""
        aggregate = self.aggregate if aggregate is None else aggregate
        if horizon != self.horizon or aggregate != self.aggregate:
            e = self.ensemble
            self.ensemble = TemporalEnsemble(aggregate, horizon, rig.ACTION_DIM, e.exp_k,
                                             min(e.open_loop_steps, horizon),
                                             blend_steps=e.blend_steps)
            self.aggregate = aggregate

    def new_episode(self) -> None:
        """A reset of the rig: forget every chunk; hold until one from this episode arrives."""
        self.ensemble.reset()
        self.step = (self.step // EPISODE_STEPS + 1) * EPISODE_STEPS - 1  # next tick: a multiple
        self.episode_start = self.step + 1
        self.last_chunk_time = -math.inf
        self._hold = None
        self._sent.clear()
        self._in_flight = None

    def observation_sent(self, step: int, now: float) -> None:
        self._sent[step] = now
        self._in_flight = (step, now)
        for s in [s for s in self._sent if s < step - 4 * self.horizon]:
            del self._sent[s]

    def observation_due(self, now: float) -> bool:
        """Whether to send an observation now: not while the last one is unanswered, unless it
        is older than three control periods or twice the measured round trip (lost, or the
        server restarted)."""
        if self._in_flight is None:
            return True
        lat = self.latency_s
        resend = max(3.0 * self.period, 2.0 * lat if math.isfinite(lat) else 0.0)
        return now - self._in_flight[1] >= resend

    def on_chunk(self, start: int, actions: np.ndarray, now: float) -> bool:
        """Take a chunk predicted from the observation of step ``start``. False when refused
        (bad values: counted in ``refused``) or unusable (``ignored``)."""
        self.counters.chunks += 1
        if self._in_flight is not None and start >= self._in_flight[0]:
            self._in_flight = None  # answered: the next tick may send again
        try:
            a = check_chunk(actions, self.limits)
            if a.shape[0] > self.horizon:
                raise ValueError(f"chunk has {a.shape[0]} rows, horizon is {self.horizon}")
        except ValueError as e:
            self.counters.refused += 1
            self.counters.last_refusal = f"chunk from step {start} refused: {e}"
            return False
        if start < self.episode_start or not self.ensemble.add(start, a):
            self.counters.ignored += 1
            return False
        self.last_chunk_time = now
        sent = self._sent.get(start)
        if sent is not None:
            self.round_trips_recent.append(now - sent)
            self.round_trips_total += 1
        return True

    @property
    def latency_s(self) -> float:
        """Median observation -> chunk round trip of the last chunks (nan before any)."""
        last = list(self.round_trips_recent)[-LATENCY_WINDOW:]
        return float(np.median(last)) if last else float("nan")

    def prefix(self, step: int) -> np.ndarray | None:
        """inpaint: the committed actions the next chunk must start with (None otherwise)."""
        if self.aggregate != "inpaint":
            return None
        lat = self.latency_s
        d = inpaint_prefix_length(0.0 if math.isnan(lat) else lat, self.rate_hz, self.horizon,
                                  self.inpaint_extra)
        p = self.ensemble.committed(step, d)
        return p if len(p) else None

    def tick(self, now: float, measured: np.ndarray | None) -> Tick:
        """The next control step's command. ``measured``: the rig's joints in the action's
        layout (arms rad, hands 0..1), None when they are missing or stale."""
        self.step += 1
        step = self.step
        if measured is None:
            self._hold = None
            return Tick(step, None, NO_STATE)
        if not self.ensemble.chunks and self.ensemble.last_action is None:
            return self._holding(step, measured, WAITING)
        if now - self.last_chunk_time > self.server_timeout:
            return self._holding(step, measured, STALE)
        r = self.ensemble.action(step)
        if r.action is None:
            return self._holding(step, measured, WAITING)
        self._hold = None
        cmd = self.guard.limit(r.action, measured)
        return Tick(step, cmd, EXECUTING if r.source == "chunk" else REPEATING, r.predictions)

    def _holding(self, step: int, measured: np.ndarray, state: str) -> Tick:
        self.counters.holds += 1
        if self._hold is None:
            self._hold = self.guard.hold(measured)
        else:
            self.guard.hold(self._hold)
        return Tick(step, self._hold.copy(), state)
