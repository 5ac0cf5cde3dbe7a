"""Temporal ensembles: which action to execute at control step t, given the chunks received.

Pure arithmetic, no ROS and no torch. A chunk is a (horizon, action_dim) array predicted from the
observation of control step ``start``: row i is the action for step ``start + i``. Chunks may
arrive late (rows for steps already passed are simply never used), out of order, or not at all.

Modes:
  mean       plain mean of every stored prediction that covers t (what the authors deployed)
  exp        ACT's weights exp(-k * i), i = 0 the OLDEST prediction for t, normalised
  latest     the newest chunk (largest start step) that covers t
  open_loop  execute ``open_loop_steps`` steps of one chunk, then switch to the newest one
  inpaint    the policy node sends :meth:`committed` (the plan for the steps that pass while
             the server computes) as a prefix with each observation, so every chunk continues
             the plan; the step's action is the mean of the chunks covering it. They all agree
             on the committed steps (a chunk carries the plan's mean there, so adding it leaves
             the mean unchanged) and, beyond, average samples of one continuation rather than
             of motions started from different plans
``auto`` (the deploy default) is the mode a checkpoint was trained for: inpaint for a policy
trained to continue a committed prefix (``model.prefix_steps`` > 0), mean (the paper's) for any
other.
Blending (``blend_steps`` k > 0, any mode): when chunks join the ones being executed, the jump
they make in the command is taken out and given back linearly over k steps, so a late chunk's
plan is reached in a ramp from the last command instead of a step.
With nothing covering t, the last executed action is repeated (``StepAction.source ==
"repeat"``); before any chunk there is no action at all (``"none"``: the caller holds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MODES = ("mean", "exp", "latest", "open_loop", "inpaint")
AUTO = "auto"  # the checkpoint's own mode: see :func:`execution_mode`
DEFAULT_EXP_K = 0.01
DEFAULT_OPEN_LOOP_STEPS = 8
DEFAULT_MAX_CHUNKS = 32  # the authors keep at most 32 predictions per step
MAX_BLEND_STEPS = 64
DEFAULT_BLEND_STEPS = 0  # the deploy default (policy node parameter blend_steps)


def execution_mode(aggregate: str, prefix_steps: int) -> str:
    """The concrete mode of ``aggregate`` for a policy trained with ``prefix_steps``."""
    if aggregate == AUTO:
        return "inpaint" if prefix_steps > 0 else "mean"
    if aggregate not in MODES:
        raise ValueError(f"aggregation mode must be {AUTO} or one of {MODES}, got {aggregate!r}")
    return aggregate


@dataclass
class StepAction:
    action: np.ndarray | None  # (action_dim,) float64, None when there never was a chunk
    source: str  # "chunk" | "repeat" | "none"
    predictions: int  # how many predictions were combined (0 for repeat / none)


@dataclass
class _Chunk:
    start: int
    actions: np.ndarray  # (horizon, action_dim) float64
    order: int  # arrival counter, breaks ties between chunks of the same start step

    @property
    def end(self) -> int:
        """First step the chunk no longer covers."""
        return self.start + self.actions.shape[0]

    def covers(self, step: int) -> bool:
        return self.start <= step < self.end


class TemporalEnsemble:
    """Chunks in, one action per control step out. Call :meth:`add` for every chunk received and
    :meth:`action` once per control step with a non-decreasing step."""

    def __init__(self, mode: str = "mean", horizon: int = 16, action_dim: int = 24,
                 exp_k: float = DEFAULT_EXP_K, open_loop_steps: int | None = None,
                 max_chunks: int = DEFAULT_MAX_CHUNKS, blend_steps: int = 0):
        if mode not in MODES:
            raise ValueError(f"aggregation mode must be one of {MODES}, got {mode!r}")
        if horizon < 1 or action_dim < 1:
            raise ValueError(f"horizon and action_dim must be positive, got {horizon}, "
                             f"{action_dim}")
        if not (math.isfinite(exp_k) and exp_k >= 0):
            raise ValueError(f"exp_k must be a finite number >= 0, got {exp_k}")
        if open_loop_steps is None:  # 8 of 16, or the whole of a shorter chunk
            open_loop_steps = min(DEFAULT_OPEN_LOOP_STEPS, horizon)
        if not 1 <= open_loop_steps <= horizon:
            raise ValueError(f"open_loop_steps must be in [1, {horizon}], got {open_loop_steps}")
        if max_chunks < 1:
            raise ValueError(f"max_chunks must be positive, got {max_chunks}")
        if isinstance(blend_steps, bool) or not 0 <= int(blend_steps) <= MAX_BLEND_STEPS:
            raise ValueError(f"blend_steps must be in 0..{MAX_BLEND_STEPS}, got {blend_steps!r}")
        self.mode = mode
        self.horizon = horizon
        self.action_dim = action_dim
        self.exp_k = float(exp_k)
        self.open_loop_steps = int(open_loop_steps)
        self.max_chunks = int(max_chunks)
        self.blend_steps = int(blend_steps)
        self.reset()

    def reset(self) -> None:
        """Forget every chunk and the last action (a new episode)."""
        self._chunks: list[_Chunk] = []
        self._arrivals = 0
        self.last_action: np.ndarray | None = None
        self._current: _Chunk | None = None  # open_loop: the chunk being executed
        self._switched_at = 0
        self._step = -1  # the last step asked for
        self._used: set[int] = set()  # arrival orders of the chunks that have been executed
        self._offsets: list[tuple[int, np.ndarray]] = []  # blending: (switch step, offset)
        self.received = 0
        self.ignored = 0  # chunks that arrived too late or too old to ever be used

    # --- input ------------------------------------------------------------------------------
    def add(self, start: int, actions: np.ndarray) -> bool:
        """Store a chunk predicted from the observation of step ``start``. Returns False when it
        can never be used (it ends before the last step asked for), True otherwise."""
        a = np.asarray(actions, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != self.action_dim or not 1 <= a.shape[0] <= self.horizon:
            raise ValueError(f"chunk must be (<= {self.horizon}, {self.action_dim}), got "
                             f"{a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("chunk has non-finite values")
        if start < 0:
            raise ValueError(f"chunk start step must be >= 0, got {start}")
        self.received += 1
        chunk = _Chunk(int(start), a.copy(), self._arrivals)
        self._arrivals += 1
        if chunk.end <= self._step:
            self.ignored += 1
            return False
        self._chunks.append(chunk)
        self._chunks.sort(key=lambda c: (c.start, c.order))
        if len(self._chunks) > self.max_chunks:
            del self._chunks[: len(self._chunks) - self.max_chunks]  # drop the oldest
        return True

    # --- output -----------------------------------------------------------------------------
    def action(self, step: int) -> StepAction:
        """The action to execute at ``step`` (steps must not go backwards)."""
        if step < self._step:
            raise ValueError(f"control step went backwards: {step} after {self._step}")
        self._step = step
        self._chunks = [c for c in self._chunks if c.end > step]
        covering = [c for c in self._chunks if c.covers(step)]
        if self.mode == "open_loop":
            chosen = self._open_loop_chunk(step, covering)
            covering = [chosen] if chosen is not None else []
        if not covering:
            if self.last_action is None:
                return StepAction(None, "none", 0)
            return StepAction(self.last_action.copy(), "repeat", 0)
        a, used = self._combine(step, covering)
        if self.blend_steps:
            a = self._blend(step, a, covering)
        self._used = {c.order for c in self._chunks} & (self._used | {c.order for c in covering})
        self.last_action = a.copy()
        return StepAction(a, "chunk", used)

    def _blend(self, step: int, a: np.ndarray, covering: list[_Chunk]) -> np.ndarray:
        """Blending: when chunks join the executed ones, the jump they make is taken out and
        given back linearly over ``blend_steps`` steps, so the command stays continuous however
        far a late chunk's plan is from the one being executed."""
        k = self.blend_steps
        self._offsets = [(s, o) for s, o in self._offsets if step - s < k]
        joined = [c for c in covering if c.order not in self._used]
        offset = self._offset_at(step)
        if joined and self.last_action is not None:
            before = [c for c in covering if c.order in self._used]
            ref = (self._combine(step, before)[0] + offset if before
                   else self.last_action)  # the plan without them, or the last command
            self._offsets.append((step, ref - a - offset))
            offset = self._offset_at(step)
        return a + offset

    def _offset_at(self, step: int) -> np.ndarray:
        k = self.blend_steps
        out = np.zeros(self.action_dim)
        for s, o in self._offsets:
            out += o * max(0.0, 1.0 - (step - s + 1) / (k + 1))
        return out

    def _combine(self, step: int, covering: list[_Chunk]) -> tuple[np.ndarray, int]:
        """The mode's action for ``step`` from the chunks covering it (oldest first), and how
        many predictions it combined."""
        rows = np.stack([c.actions[step - c.start] for c in covering])
        if self.mode in ("mean", "inpaint"):
            return rows.mean(axis=0), len(rows)
        if self.mode == "exp":
            w = np.exp(-self.exp_k * np.arange(len(rows)))  # covering is oldest first
            return (w[:, None] * rows).sum(axis=0) / w.sum(), len(rows)
        return rows[-1], 1  # latest: the newest; open_loop: the one chosen chunk

    def _open_loop_chunk(self, step: int, covering: list[_Chunk]) -> _Chunk | None:
        """Keep the current chunk for ``open_loop_steps`` steps, then take the newest one (or go
        on with the current one while nothing newer covers the step)."""
        cur = self._current
        if cur is not None and cur.covers(step) and step - self._switched_at < self.open_loop_steps:
            return cur
        if not covering:
            self._current = None
            return None
        newest = covering[-1]
        if newest is not cur:
            self._current, self._switched_at = newest, step
        return newest

    def committed(self, step: int, length: int) -> np.ndarray:
        """The actions the plan holds for steps ``step .. step + length - 1`` (inpaint's prefix):
        for each, the combination of the chunks held now that covers it (inpaint's mean),
        stopping at the first step no chunk covers. (0, action_dim) when there is no plan."""
        rows = []
        for s in range(step, step + max(length, 0)):
            covering = [c for c in self._chunks if c.covers(s)]
            if not covering:
                break
            rows.append(self._combine(s, covering)[0] + (self._offset_at(s) if self.blend_steps
                                                         else 0.0))
        return np.array(rows).reshape(len(rows), self.action_dim)

    @property
    def chunks(self) -> int:
        return len(self._chunks)
