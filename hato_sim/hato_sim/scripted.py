"""Scripted motions for the simulated rig: a small IK and pose helpers.

Used by tests and tools that need to put a hand somewhere (press a block, pick an object) without
an operator. Teleop has its own IK; this one only needs to be simple and reliable.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hato import rig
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


def hand_to_flange(side: str) -> np.ndarray:
    """Rotation from the hand frame to the flange frame (hand mounting, see hato_sim.scene)."""
    R = np.eye(3)
    if side == "right":  # hand +y is the flange's +x
        R = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return R


def flange_pose_for_hand(side: str, T_hand_world: np.ndarray) -> np.ndarray:
    """Flange pose in the world that puts the hand frame at ``T_hand_world``."""
    T = T_hand_world.copy()
    T[:3, :3] = T_hand_world[:3, :3] @ hand_to_flange(side).T
    return T


def solve_ik(side: str, T_base: np.ndarray, q0: np.ndarray, iters: int = 200,
             tol: float = 1e-6, damping: float = 1e-3) -> tuple[np.ndarray, bool]:
    """Damped least squares IK for the flange pose ``T_base`` (in the arm base frame)."""
    m = arm_model(side)
    target = pin.SE3(T_base[:3, :3], T_base[:3, 3])
    q = np.asarray(q0, dtype=float).copy()
    for _ in range(iters):
        pin.framesForwardKinematics(m.model, m.data, q)
        cur = m.data.oMf[m.tool_frame_id]
        err = pin.log6(cur.actInv(target)).vector
        if np.linalg.norm(err) < tol:
            return q, True
        J = pin.computeFrameJacobian(m.model, m.data, q, m.tool_frame_id, pin.LOCAL)
        dq = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), err)
        q = np.clip(q + dq, rig.ARM_LOWER, rig.ARM_UPPER)
    return q, False


# Seeds for IK from far away: the reset pose, and elbow-up top-down configurations.
IK_SEEDS = (
    np.array([-1.57, -1.9, 1.9, -1.57, -1.57, 0.0]),
    np.array([1.57, -1.9, 1.9, -1.57, -1.57, 0.0]),
    np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0]),
    np.array([3.14, -1.2, 1.5, -1.9, -1.57, 0.0]),
)


def reach(sim, side: str, T_hand_world: np.ndarray, seed: np.ndarray | None = None) -> np.ndarray:
    """Joint vector that puts the hand frame at ``T_hand_world``; the nearest of several tries."""
    T_base = np.linalg.inv(sim.base_pose(side)) @ flange_pose_for_hand(side, T_hand_world)
    q_now = sim.arm_q(side) if seed is None else np.asarray(seed, dtype=float)
    best = None
    for s0 in (q_now, *IK_SEEDS):
        q, ok = solve_ik(side, T_base, s0)
        if ok:
            q = q_now + (q - q_now + np.pi) % (2 * np.pi) - np.pi  # nearest equivalent angles
            q = np.clip(q, rig.ARM_LOWER, rig.ARM_UPPER)
            if best is None or np.abs(q - q_now).sum() < np.abs(best - q_now).sum():
                best = q
            if s0 is q_now:
                break
    if best is None:
        raise RuntimeError(f"no IK solution for the {side} hand at {T_hand_world[:3, 3]}")
    return best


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
