"""The teleop loop without middleware: scripted operator -> mapping/IK/hand cores -> Sim.

The same cores the nodes wrap, at the same rates (Quest 72 Hz, arms 100 Hz, hands 30 Hz, physics
500 Hz), stepped in one process as fast as the CPU allows. It measures what the scripted
operator achieves before any transport is involved, and it is what the graph test is compared
against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hato import rig
from hato_teleop.arm_control import ArmTeleop
from hato_teleop.hand_mapping import HandMapper
from hato_teleop.scripted import OperatorObservation, ScriptedOperator


@dataclass
class EpisodeResult:
    task: str
    seed: int
    success: bool
    pickup: bool
    sim_time: float
    ik_failures: int
    velocity_limited: int


def _pose(pos: np.ndarray, quat_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = quat_wxyz
    t = np.eye(4)
    t[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    t[:3, 3] = pos
    return t


def observe(sim, obs: OperatorObservation) -> OperatorObservation:
    obs.t = sim.time
    obs.objects = {k: _pose(p, q) for k, (p, q) in sim.object_poses().items()}
    for s in rig.SIDES:
        obs.eef[s] = sim.eef_pose(s)
        obs.arm_q[s] = sim.arm_q(s)
        obs.hand_q[s] = sim.hand_q(s)
    obs.success = sim.success
    return obs


def run_episode(task: str, seed: int, init: str = "default", max_time: float | None = None,
                quest_hz: float = 72.0,
                arm_hz: float = 100.0, hand_hz: float = 30.0, hand_max_step: float = 0.1,
                sim=None, verbose: bool = False, thumb: str | None = None) -> EpisodeResult:
    """One episode; ``max_time`` (simulated seconds) defaults to the task's
    (hato_teleop.plans.episode_time). The hands' thumb model is ``sim``'s, else ``thumb``
    (default: the rig's)."""
    from hato_sim.sim import Sim

    from hato_teleop.plans import episode_time

    if max_time is None:
        max_time = episode_time(task)
    if sim is None:
        sim = Sim(task, seed, init, camera_height=48, camera_width=64,
                  **({"thumb": thumb} if thumb else {}))
    else:
        if thumb and thumb != sim.thumb:
            raise ValueError(f"thumb {thumb!r} asked for, but the sim has {sim.thumb!r}")
        sim.reset(task, seed, init)
    op = ScriptedOperator(task, seed, thumb=sim.thumb)
    arms = {s: ArmTeleop(s, "ik", rate_hz=arm_hz) for s in rig.SIDES}
    hands = {s: HandMapper("relative") for s in rig.SIDES}
    hand_cmd = {s: np.array(rig.HAND_RESET_NORM, dtype=float) for s in rig.SIDES}
    obs = OperatorObservation(task=task)
    frame = None
    next_q = next_a = next_h = 0.0
    done_at = None
    phase = None
    while sim.time < max_time:
        t = sim.time
        if t >= next_q:
            next_q += 1.0 / quest_hz
            frame = op.step(observe(sim, obs))
            if verbose and op.i >= 0 and op.plan[op.i].name != phase:
                phase = op.plan[op.i].name
                print(f"{t:6.2f} {phase}", flush=True)
        if frame is not None and t >= next_a:
            next_a += 1.0 / arm_hz
            for s, a in arms.items():
                c = frame.controllers[s]
                r = a.step(c.pose, c.trigger, sim.arm_q(s))
                if r.q_command is not None:
                    sim.set_arm_targets(s, r.q_command)
        if frame is not None and t >= next_h:
            next_h += 1.0 / hand_hz
            for s, m in hands.items():
                c = frame.controllers[s]
                goal = m.command(c.grip, c.thumbstick)
                hand_cmd[s] = hand_cmd[s] + np.clip(goal - hand_cmd[s], -hand_max_step,
                                                    hand_max_step)
                sim.set_hand_targets(s, np.deg2rad(m.to_degrees(hand_cmd[s])))
        sim.step(1)
        if sim.success:
            break
        if op.done and done_at is None:
            done_at = sim.time
        if done_at is not None and sim.time > done_at + 1.5:
            break
    return EpisodeResult(task, seed, bool(sim.success), bool(sim.pickup), sim.time,
                         sum(a.counters.ik_failures for a in arms.values()),
                         sum(a.counters.velocity_limited for a in arms.values()))
