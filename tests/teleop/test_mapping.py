"""Frame conventions and the clutch: what the operator feels when moving a controller."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hato_teleop.mapping import ClutchMapper, check_rotation, pose_error, rot_z

from hato import rig

S2 = math.sqrt(0.5)
# The operator's hand directions in the Quest stream's frame (x left, y down, z back).
QUEST_FORWARD = np.array([0.0, 0.0, -1.0])
QUEST_LEFT = np.array([1.0, 0.0, 0.0])
QUEST_UP = np.array([0.0, -1.0, 0.0])
# World: the robot looks along -y, the operator's left is +x, z up. The same directions in each
# arm's base frame, worked out by hand: the left base is yawed +45 deg, so world -y is
# (-s, -c) and world +x is (c, -s) there; the right base is yawed -45 deg: (s, -c) and (c, s).
WORLD = {"forward": [0, -1, 0], "left": [1, 0, 0], "up": [0, 0, 1]}
EXPECTED = {
    "left": {"forward": [-S2, -S2, 0], "left": [S2, -S2, 0], "up": [0, 0, 1]},
    "right": {"forward": [S2, -S2, 0], "left": [S2, S2, 0], "up": [0, 0, 1]},
}


def ctrl(p=(0.0, -1.2, 0.0), rot=None) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = p
    if rot is not None:
        t[:3, :3] = rot
    return t


def eef0() -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = [0.3, -0.4, 0.3]
    t[:3, :3] = rot_z(0.3) @ np.array([[1, 0, 0], [0, -1, 0], [0, 0, -1.0]])
    return t


@pytest.mark.parametrize("side", rig.SIDES)
@pytest.mark.parametrize("direction,vec", [("forward", QUEST_FORWARD), ("left", QUEST_LEFT),
                                           ("up", QUEST_UP)])
def test_controller_motion_moves_eef_in_robot_direction(side, direction, vec):
    m = ClutchMapper(side, translation_scale=2.0)
    start = ctrl()
    m.update(start, 1.0, eef0())
    moved = start.copy()
    moved[:3, 3] += 0.05 * vec
    target, _ = m.update(moved, 1.0, eef0())
    d = target[:3, 3] - eef0()[:3, 3]
    np.testing.assert_allclose(d, 0.1 * np.array(EXPECTED[side][direction]), atol=1e-9)
    # Only translation: the tool keeps its orientation.
    np.testing.assert_allclose(target[:3, :3], eef0()[:3, :3], atol=1e-12)
    # And in world terms the motion is world forward / left / up.
    np.testing.assert_allclose(rot_z(rig.ARM_BASE_YAW[side]) @ d / 0.1, WORLD[direction],
                               atol=1e-9)


@pytest.mark.parametrize("side", rig.SIDES)
def test_controller_yaw_turns_tool_about_vertical(side):
    m = ClutchMapper(side)
    m.update(ctrl(), 1.0, eef0())
    # Turning the controller 0.2 rad about the Quest's up axis (-y) = about world/base z.
    c, s = math.cos(-0.2), math.sin(-0.2)
    ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    target, _ = m.update(ctrl(rot=ry), 1.0, eef0())
    np.testing.assert_allclose(target[:3, :3], rot_z(0.2) @ eef0()[:3, :3], atol=1e-12)
    np.testing.assert_allclose(target[:3, 3], eef0()[:3, 3], atol=1e-12)


def test_translation_scale_parameter():
    for scale in (1.0, 3.0):
        m = ClutchMapper("left", translation_scale=scale)
        m.update(ctrl(), 1.0, eef0())
        target, _ = m.update(ctrl((0.0, -1.25, 0.0)), 1.0, eef0())
        assert target[2, 3] - eef0()[2, 3] == pytest.approx(0.05 * scale)


def test_clutch_no_motion_while_released_and_no_jump_on_engage():
    m = ClutchMapper("right")
    # Released: whatever the controller does, no target.
    for y in (1.0, 1.5, 0.5):
        target, ev = m.update(ctrl((0.3, y, 0.1)), 0.2, eef0())
        assert target is None and not ev.engaged
    # Exactly at the threshold is still released.
    assert m.update(ctrl(), 0.5, eef0())[0] is None
    # Rising edge far from where the controller was at the start: target = current EEF.
    target, ev = m.update(ctrl((0.7, 0.2, -0.4)), 0.9, eef0())
    assert ev.rising and ev.engaged
    np.testing.assert_allclose(target, eef0())


def test_reengage_continues_from_where_the_arm_is():
    m = ClutchMapper("left")
    m.update(ctrl((0.0, -1.0, 0.0)), 1.0, eef0())
    target, _ = m.update(ctrl((0.0, -1.1, 0.0)), 1.0, eef0())  # up 10 cm -> 20 cm
    arm_now = target.copy()
    # Release, move the controller back down (the arm must not follow) ...
    assert m.update(ctrl((0.0, -0.9, 0.0)), 0.0, arm_now)[0] is None
    # ... and re-engage there: the target starts at the arm's pose, not at the controller's.
    t2, ev = m.update(ctrl((0.0, -0.9, 0.0)), 1.0, arm_now)
    assert ev.rising
    np.testing.assert_allclose(t2, arm_now)
    # Further upward motion now adds on top: the ratchet the clutch exists for.
    t3, _ = m.update(ctrl((0.0, -1.0, 0.0)), 1.0, arm_now)
    assert t3[2, 3] == pytest.approx(eef0()[2, 3] + 0.4)


def test_inverse_map_round_trip():
    m = ClutchMapper("right")
    rng = np.random.default_rng(1)
    m.update(ctrl(), 1.0, eef0())
    for _ in range(20):
        tgt = eef0()
        tgt[:3, 3] += rng.normal(0, 0.1, 3)
        a = rng.normal(0, 0.5, 3)
        th = np.linalg.norm(a)
        k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]]) / th
        r = np.eye(3) + math.sin(th) * k + (1 - math.cos(th)) * k @ k
        tgt[:3, :3] = r @ tgt[:3, :3]
        c = m.controller_for_target(tgt)
        back, _ = m.update(c, 1.0, eef0())
        pe, re = pose_error(back, tgt)
        assert pe < 1e-12 and re < 1e-7


def test_bad_inputs_are_clear_errors():
    m = ClutchMapper("left")
    bad = ctrl()
    bad[0, 3] = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        m.update(bad, 1.0, eef0())
    with pytest.raises(ValueError, match="trigger"):
        m.update(ctrl(), float("nan"), eef0())
    with pytest.raises(ValueError, match="translation_scale"):
        ClutchMapper("left", translation_scale=0.0)
    with pytest.raises(ValueError, match="side"):
        ClutchMapper("middle")
    with pytest.raises(ValueError, match="rotation"):
        check_rotation(np.diag([1.0, 1.0, -1.0]))
