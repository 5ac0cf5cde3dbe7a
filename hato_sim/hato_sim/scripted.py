"""Scripted motions for the simulated rig: put a hand somewhere without an operator.

Used by tests and tools that need to press a block or look at the scene with a wrist camera. They
use the project's one IK (hato.robot.ik) and hand mount (hato.rig.hand_mount). The scripted
*operators* that perform the tasks live in hato_teleop.scripted: the same task scripts drive the
graph (through the Quest stream) and the in-process loop (hato_teleop.inprocess).
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin

from hato import rig
from hato.robot.ik import ArmIK
from hato.robot.model import arm_model


def look_down_pose(position: np.ndarray, palm_dir: np.ndarray) -> np.ndarray:
    """World pose of a flange pointing straight down with the palm normal along ``palm_dir``.

    ``palm_dir`` is the hand's +y (palm normal); for the right hand that is the flange's +x.
    """
    z = np.array([0.0, 0.0, -1.0])
    y = np.asarray(palm_dir, dtype=float)
    y = y - z * (y @ z)
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = position
    return T


def flange_pose_for_hand(side: str, T_hand_world: np.ndarray) -> np.ndarray:
    """Flange pose in the world that puts the hand frame at ``T_hand_world``."""
    return T_hand_world @ np.linalg.inv(rig.hand_mount(side))


@functools.cache
def _far_ik(side: str) -> ArmIK:
    """The arm IK with a tight tolerance and room to converge from a distant seed."""
    return ArmIK(side, pos_tol=1e-5, rot_tol=1e-4, max_iters=200)


@functools.cache
def _track_ik(side: str) -> ArmIK:
    """The arm IK as teleop runs it: a few iterations from the last command."""
    return ArmIK(side, max_iters=50)


# Seeds for IK from far away: elbow-up configurations reaching along -x and +x of the base.
IK_SEEDS = tuple(
    np.array([pan, -1.57, lift_elbow, -1.57, -1.57, 0.0])
    for pan in (0.0, np.pi, -np.pi / 2, np.pi / 2, -np.pi)
    for lift_elbow in (1.57, 2.2, 1.0)
)
MIN_LINK_HEIGHT = 0.03  # elbow and wrists stay this far above the table top


def _elbow_up(sim, side: str, q: np.ndarray) -> bool:
    """A solution that keeps the upper arm above horizontal and the links above the table."""
    from hato_sim.layout import TABLE_TOP_Z

    lift = (q[1] + np.pi) % (2 * np.pi) - np.pi
    if not -np.pi <= lift <= 0.0:
        return False
    m = arm_model(side)
    pin.forwardKinematics(m.model, m.data, q)
    base = sim.base_pose(side)
    for j in range(3, m.model.njoints):  # elbow, wrist 1..3 joint origins
        z = (base @ np.append(m.data.oMi[j].translation, 1.0))[2]
        if z < TABLE_TOP_Z + MIN_LINK_HEIGHT:
            return False
    return True


def reach(sim, side: str, T_hand_world: np.ndarray, seed: np.ndarray | None = None) -> np.ndarray:
    """Elbow-up joint vector that puts the hand frame at ``T_hand_world``, nearest to ``seed``."""
    T_base = np.linalg.inv(sim.base_pose(side)) @ flange_pose_for_hand(side, T_hand_world)
    q_now = sim.arm_q(side) if seed is None else np.asarray(seed, dtype=float)
    best = None
    for s0 in (q_now, *IK_SEEDS):
        r = _far_ik(side).solve(T_base, s0)
        q = r.q
        if not r.success:
            continue
        q = q_now + (q - q_now + np.pi) % (2 * np.pi) - np.pi  # nearest equivalent angles
        if np.any(q < rig.ARM_LOWER) or np.any(q > rig.ARM_UPPER) or not _elbow_up(sim, side, q):
            continue
        if best is None or np.abs(q - q_now).sum() < np.abs(best - q_now).sum():
            best = q
        if s0 is q_now:
            break  # a solution next to where the arm is: no need to look further
    if best is None:
        raise RuntimeError(f"no elbow-up IK solution for the {side} hand at {T_hand_world[:3, 3]}")
    return best


def _slerp_pose(T0: np.ndarray, T1: np.ndarray, a: float) -> np.ndarray:
    M0 = pin.SE3(T0[:3, :3], T0[:3, 3])
    M1 = pin.SE3(T1[:3, :3], T1[:3, 3])
    return (M0 * pin.exp6(a * pin.log6(M0.actInv(M1)))).homogeneous


def hand_pose_world(sim, side: str) -> np.ndarray:
    """Current pose of the hand frame in the world."""
    return sim.tool_pose_world(side) @ rig.hand_mount(side)


def move_hands(sim, targets: dict, duration: float, hands: dict | None = None,
               rate_hz: float = 100.0) -> None:
    """Move hands along straight Cartesian paths to ``targets`` (side -> world hand pose),
    solving IK at every command like a teleop stream; ``hands`` holds normalised hand commands."""
    start = {s: hand_pose_world(sim, s) for s in targets}
    q = {s: sim.arm_q(s) for s in targets}
    n = max(1, int(round(duration * rate_hz)))
    per = max(1, int(round(1.0 / (rate_hz * sim.timestep))))
    for k in range(1, n + 1):
        a = k / n
        a = a * a * (3 - 2 * a)
        for s, T in targets.items():
            Tb = np.linalg.inv(sim.base_pose(s)) @ flange_pose_for_hand(
                s, _slerp_pose(start[s], T, a))
            q[s] = _track_ik(s).solve(Tb, q[s]).q
            sim.set_arm_targets(s, q[s])
        for s, h in (hands or {}).items():
            sim.set_hand_targets(s, h, normalized=True)
        sim.step(per)


def move_arm(sim, side: str, q_goal: np.ndarray, duration: float, rate_hz: float = 100.0,
             hand=None) -> None:
    """Stream a straight joint-space trajectory to one arm at ``rate_hz`` (like teleop does)."""
    q_start = sim.arm_q(side)
    n = max(1, int(round(duration * rate_hz)))
    per = max(1, int(round(1.0 / (rate_hz * sim.timestep))))
    for k in range(1, n + 1):
        a = k / n
        a = a * a * (3 - 2 * a)  # smooth start and stop
        sim.set_arm_targets(side, q_start + a * (q_goal - q_start))
        if hand is not None:
            sim.set_hand_targets(side, hand, normalized=True)
        sim.step(per)
