"""The Cartesian safety box on the policy path: a joint target whose tool position (forward
kinematics of the one arm model) leaves the box is clipped back inside or refused, and counted."""

from __future__ import annotations

import numpy as np
import pytest
from hato_policy.control import EXECUTING, PolicyController
from hato_policy.safety import ActionGuard, Limits
from hato_teleop.safety_box import SafetyBox, joint_command_into_box

from hato import rig
from hato.robot.ik import ArmIK

from .conftest import measured

SL = rig.action_slices()
LEFT = SL["left_arm"]
FLOOR_BELOW = 0.01  # the box's floor lies this far (m) below the tool at the reset pose


def tool(q: np.ndarray, side: str = "left") -> np.ndarray:
    return ArmIK(side).fk(q)[:3, 3]


def floor_box(mode: str) -> SafetyBox:
    """A box around the left tool at the reset pose whose floor is 1 cm below it."""
    p0 = tool(rig.arm_reset_rad("left"))
    return SafetyBox(p0 - np.array([1.0, 1.0, FLOOR_BELOW]), p0 + 1.0, mode)


def lowered(m: np.ndarray, metres: float) -> np.ndarray:
    """The action with the left tool ``metres`` lower (same orientation), from the one IK."""
    ik = ArmIK("left")
    target = ik.fk(m[LEFT])
    target[2, 3] -= metres
    res = ik.solve(target, m[LEFT])
    assert res.success
    a = m.copy()
    a[LEFT] = res.q
    a[SL["left_hand"]] = 0.25
    return a


def test_a_target_inside_the_box_passes_unchanged():
    for mode in ("clip", "refuse"):
        guard = ActionGuard(Limits(), 0.1, {"left": floor_box(mode), "right": None})
        m = measured()
        a = lowered(m, 0.005)  # 5 mm down: above the floor
        np.testing.assert_array_equal(guard.limit(a, m), a)
        assert (guard.box_clipped, guard.box_refused) == (0, 0)


def test_a_target_below_the_floor_is_clipped_back_inside_and_counted():
    box = floor_box("clip")
    guard = ActionGuard(Limits(), 0.1, {"left": box})
    m = measured()
    a = lowered(m, 0.03)  # 3 cm down: 2 cm below the floor
    assert tool(a[LEFT])[2] < box.lower[2] - 0.015
    out = guard.limit(a, m)
    p = tool(out[LEFT])
    assert box.contains(p, 1e-6)
    assert p[2] == pytest.approx(box.lower[2], abs=1e-3)  # it went down as far as allowed
    np.testing.assert_allclose(p[:2], tool(a[LEFT])[:2], atol=2e-3)  # and kept x, y
    assert np.abs(out[LEFT] - m[LEFT]).max() <= 1.5 * 0.1 + 1e-9  # still speed-limited
    np.testing.assert_array_equal(out[SL["right_arm"]], a[SL["right_arm"]])  # no box there
    np.testing.assert_allclose(out[SL["left_hand"]], 0.25)  # hands are not the box's business
    assert (guard.box_clipped, guard.box_refused) == (1, 0)
    assert "left arm" in guard.last_box_event and "clipped" in guard.last_box_event


def test_a_target_below_the_floor_is_refused_and_counted():
    guard = ActionGuard(Limits(), 0.1, {"left": floor_box("refuse")})
    m = measured()
    out = guard.limit(lowered(m, 0.03), m)
    np.testing.assert_array_equal(out[LEFT], m[LEFT])  # the previous command (the hold) stays
    assert (guard.box_clipped, guard.box_refused) == (0, 1)
    assert "refused" in guard.last_box_event
    # the next target inside goes through again
    a = lowered(m, 0.005)
    np.testing.assert_allclose(guard.limit(a, m)[LEFT], a[LEFT])
    assert guard.box_refused == 1


def test_an_arm_outside_its_box_may_come_back_but_not_go_further_out():
    m = lowered(measured(), 0.03)  # the arm stands 2 cm below the floor
    up = lowered(m, -0.01)  # 1 cm up: still outside, but closer
    refuse = ActionGuard(Limits(), 0.1, {"left": floor_box("refuse")})
    refuse.hold(m)
    np.testing.assert_allclose(refuse.limit(up, m)[LEFT], up[LEFT])  # the way back is open
    assert refuse.box_refused == 0
    np.testing.assert_allclose(refuse.limit(lowered(m, 0.01), m)[LEFT], up[LEFT])  # out: no
    assert refuse.box_refused == 1
    clip = ActionGuard(Limits(), 0.1, {"left": floor_box("clip")})
    clip.hold(m)
    out = clip.limit(up, m)[LEFT]  # clipped: all the way back onto the floor
    assert floor_box("clip").contains(tool(out), 1e-6)
    assert (clip.box_clipped, clip.box_refused) == (1, 0)


def test_the_controller_keeps_the_tool_above_the_floor_through_a_chunk():
    box = floor_box("clip")
    core = PolicyController("latest", server_timeout=10.0, safety_boxes={"left": box})
    m = measured()
    core.tick(0.0, m)
    chunk = np.stack([lowered(m, 0.004 * (i + 1)) for i in range(16)])  # down 6.4 cm in all
    assert core.on_chunk(0, chunk, now=0.0)
    lowest, here = np.inf, m
    for i in range(1, 16):
        t = core.tick(0.1 * i, here)
        assert t.state == EXECUTING
        here = t.command  # the arm follows each command
        lowest = min(lowest, tool(t.command[LEFT])[2])
        assert box.contains(tool(t.command[LEFT]), 1e-6)
    assert lowest == pytest.approx(box.lower[2], abs=1e-3)
    assert core.guard.box_clipped >= 10


def test_clipping_a_joint_target_uses_the_one_ik_and_fails_cleanly():
    box = floor_box("clip")
    ik = ArmIK("left")
    q = lowered(measured(), 0.03)[LEFT]
    q_in = joint_command_into_box(q, box, ik)
    assert q_in is not None and box.contains(ik.fk(q_in)[:3, 3])
    tight = ArmIK("left", max_iters=1)  # one iteration cannot reach a target 2 cm away
    assert joint_command_into_box(q, box, tight) is None


def test_boxes_name_a_real_side():
    with pytest.raises(ValueError, match="side"):
        ActionGuard(Limits(), 0.1, {"middle": floor_box("clip")})


def test_an_interpolated_command_that_bows_out_of_the_box_is_held():
    """Between two checked steps the node streams joint-space interpolations; the tool's path
    between two positions inside the box can leave it (here the shoulder pan swings the tool on
    an arc that bulges past the box's face), so every interpolated command is checked too."""
    m = measured()
    a, b = m.copy(), m.copy()
    a[LEFT.start] -= 0.3
    b[LEFT.start] += 0.3
    pa, pb = tool(a[LEFT]), tool(b[LEFT])
    box = SafetyBox(np.minimum(pa, pb) - 0.001, np.maximum(pa, pb) + 0.001, "refuse")
    half = 0.5 * (a + b)
    assert not box.contains(tool(half[LEFT]))  # the arc's middle lies outside
    guard = ActionGuard(Limits(), 0.1, {"left": box})
    guard.hold(a)
    near = a + 0.05 * (b - a)
    np.testing.assert_array_equal(guard.between(near, a), near)  # inside: unchanged
    assert guard.box_refused == 0
    out = guard.between(half, near)
    np.testing.assert_array_equal(out[LEFT], near[LEFT])  # the last command sent is held
    np.testing.assert_array_equal(out[SL["right_arm"]], half[SL["right_arm"]])
    assert guard.box_refused == 1 and "interpolated" in guard.last_box_event
    no_box = ActionGuard(Limits(), 0.1)
    np.testing.assert_array_equal(no_box.between(half, None), half)
