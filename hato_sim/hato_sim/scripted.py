"""Scripted motions for the simulated rig: a small IK, Cartesian moves and scripted operators.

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
        q, ok = solve_ik(side, T_base, s0)
        if not ok:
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
    T = sim.tool_pose_world(side).copy()
    T[:3, :3] = T[:3, :3] @ hand_to_flange(side)
    return T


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
            q[s], _ = solve_ik(s, Tb, q[s], iters=50)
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


def _squeeze_pose(side: str, center: np.ndarray, half_width: float, gap: float) -> np.ndarray:
    """Hand pose with the fingers down and the palm facing ``center`` from the arm's side."""
    sgn = 1.0 if side == "left" else -1.0  # the left hand works from +x
    z = np.array([0.0, 0.0, -1.0])
    y = np.array([-sgn, 0.0, 0.0])  # palm normal towards the object
    T = np.eye(4)
    T[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    palm_half_thickness, palm_center = 0.017, 0.070  # hato.robot.ability_hand palm geometry
    T[:3, 3] = (center + np.array([sgn * (half_width + gap), 0.0, 0.0])
                - T[:3, 1] * palm_half_thickness - T[:3, 2] * palm_center)
    return T


def stack_blocks(sim, grip: float = 0.2) -> None:
    """Scripted operator for block_stacking: squeeze the red+blue pile between both palms, lift
    it, put it on the yellow block and let go (about 10 s of simulated time)."""
    from hato_sim.tasks import BlockStacking

    h = BlockStacking.HALF
    poses = sim.object_poses()
    red, yellow = poses["red_block"][0], poses["yellow_block"][0]
    reach_down = 0.075  # palm centre above the pile's middle: the finger tips clear the table

    def go(center, gap, duration, g=0.0, joint=False):
        targets = {s: _squeeze_pose(s, center, h, gap) for s in rig.SIDES}
        hands = {s: np.array([g, g, g, g, 0.3, 0.0]) for s in rig.SIDES}
        if joint:
            for s in rig.SIDES:
                move_arm(sim, s, reach(sim, s, targets[s]), duration, hand=hands[s])
        else:
            move_hands(sim, targets, duration, hands)

    c = red + np.array([0.0, 0.0, h + reach_down])
    go(c + [0, 0, 0.12], 0.06, 2.0, joint=True)
    go(c, 0.06, 1.0)
    go(c, -0.008, 0.8)  # squeeze
    go(c, -0.008, 0.3, grip)
    go(c + [0, 0, 0.12], -0.008, 1.5, grip)  # lift
    c2 = yellow + np.array([0.0, 0.0, 3 * h + reach_down])
    go(c2 + [0, 0, 0.06], -0.008, 2.0, grip)  # carry over the yellow block
    go(c2 + [0, 0, 0.004], -0.008, 1.0, grip)  # set down
    go(c2 + [0, 0, 0.004], 0.05, 0.8)  # release
    go(c2 + [0, 0, 0.15], 0.05, 1.0)  # and back off


def _object_axis(sim, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Position and long (body x) axis of a free body."""
    p, q = sim.object_poses()[name]
    w, x, y, z = q
    axis = np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])
    return p, axis


def _palm_down_pose(point: np.ndarray, axis: np.ndarray, radius: float, height: float,
                    mcp_offset: float = -0.015) -> np.ndarray:
    """Hand pose with the palm down on a lying cylinder, fingers across its axis (away from the
    robot), the finger roots ``mcp_offset`` short of the grasp point."""
    palm_end, pad = 0.115, 0.023  # hato.robot.ability_hand: MCP line, palm face from the axis
    fwd = np.array([axis[1], -axis[0], 0.0])
    if fwd[1] > 0:
        fwd = -fwd
    fwd /= np.linalg.norm(fwd)
    y = np.array([0.0, 0.0, -1.0])
    T = np.eye(4)
    T[:3, :3] = np.column_stack([np.cross(y, fwd), y, fwd])
    T[:3, 3] = point + fwd * (mcp_offset - palm_end) + [0.0, 0.0, radius + pad + height]
    return T


def handover(sim, fingers: float = 0.9, pre: float = 0.3, thumb=(0.6, 0.3)) -> None:
    """Scripted operator for slippery_handover: the right hand picks the object off the box with
    a caging power grasp, brings it to the middle, the left hand grasps its other half, the right
    hand lets go and backs off (about 11 s of simulated time)."""
    from hato_sim.tasks import SlipperyHandover

    r = SlipperyHandover.RADIUS
    flex, rot = thumb
    open_ = np.array([pre] * 4 + [flex * 0.8, rot])
    closed = np.array([fingers] * 4 + [flex, rot])
    empty = np.array([0.0, 0.0, 0.0, 0.0, 0.2, rot])

    def grip(side, point, axis, other=None):
        """Descend on ``point`` pre-shaped, then close."""
        others = other or {}
        move_hands(sim, {side: _palm_down_pose(point, axis, r, 0.002)}, 0.6,
                   {side: open_, **others})
        for g in np.linspace(0.0, 1.0, 25):
            move_hands(sim, {side: _palm_down_pose(point, axis, r, 0.002)}, 0.02,
                       {side: open_ + g * (closed - open_), **others})
        sim.step(100)

    p, axis = _object_axis(sim, "object")
    right_at = p - axis * 0.045  # the right hand takes the half nearer to it (-x)
    if axis[0] < 0:
        right_at = p + axis * 0.045
    move_hands(sim, {"right": _palm_down_pose(right_at, axis, r, 0.06)}, 2.0, {"right": open_})
    grip("right", right_at, axis)
    # lift and bring it to the middle, level
    T = _palm_down_pose(right_at, axis, r, 0.15)
    move_hands(sim, {"right": T}, 1.0, {"right": closed})
    mid = T.copy()
    mid[:3, 3] += [0.10, 0.0, 0.0]
    move_hands(sim, {"right": mid}, 1.5, {"right": closed})
    # the left hand comes from above onto the other half
    p, axis = _object_axis(sim, "object")
    sgn = 1.0 if axis[0] >= 0 else -1.0
    left_at = p + sgn * axis * 0.05
    hold = {"right": closed}
    above = _palm_down_pose(left_at, axis, r, 0.15)
    above[:3, 3] += [0.10, 0.0, 0.0]
    move_hands(sim, {"left": above}, 2.0, {"left": open_, **hold})
    move_hands(sim, {"left": _palm_down_pose(left_at, axis, r, 0.06)}, 1.0, {"left": open_, **hold})
    grip("left", left_at, axis, hold)
    # the right hand opens and backs off
    keep = _palm_down_pose(left_at, axis, r, 0.002)
    for g in np.linspace(1.0, 0.0, 25):
        move_hands(sim, {"left": keep}, 0.02,
                   {"left": closed, "right": empty + g * (closed - empty)})
    away = hand_pose_world(sim, "right")
    away[:3, 3] += [-0.15, 0.05, 0.08]
    move_hands(sim, {"right": away, "left": keep}, 1.0, {"right": empty, "left": closed})
