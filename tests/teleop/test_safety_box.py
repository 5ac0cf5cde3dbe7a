"""The Cartesian safety box: the core checks, and the arm controller applying them."""

from __future__ import annotations

import numpy as np
import pytest
from hato_teleop.arm_control import ArmTeleop
from hato_teleop.ik import ArmIK
from hato_teleop.safety_box import SafetyBox, apply_safety_box, joint_command_allowed

from hato import rig
from hato.robot.model import arm_model


def controller(dz: float = 0.0) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = [0.0, -1.2 - dz, 0.0]  # the Quest stream's y points down: dz > 0 is up
    return t


def pose_at(p) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = p
    return t


def test_box_parameter_and_bad_bounds():
    assert SafetyBox.from_parameter([]) is None
    box = SafetyBox.from_parameter([-0.5, -0.6, 0.1, 0.5, 0.2, 0.8], "refuse")
    np.testing.assert_array_equal(box.lower, [-0.5, -0.6, 0.1])
    assert box.mode == "refuse"
    with pytest.raises(ValueError, match="6 values"):
        SafetyBox.from_parameter([0.0, 1.0])
    with pytest.raises(ValueError, match="lower < upper"):
        SafetyBox.from_parameter([0, 0, 0.5, 1, 1, 0.4])
    with pytest.raises(ValueError, match="finite"):
        SafetyBox.from_parameter([0, 0, 0, 1, 1, np.nan])
    with pytest.raises(ValueError, match="mode"):
        SafetyBox.from_parameter([0, 0, 0, 1, 1, 1], "ignore")


def test_pose_targets_are_clipped_or_refused():
    box = SafetyBox(np.array([-1.0, -1.0, 0.2]), np.array([1.0, 1.0, 1.0]))
    inside = apply_safety_box(pose_at([0.3, 0.1, 0.5]), box)
    assert not inside.outside and not inside.clipped
    target = pose_at([1.4, 0.1, 0.05])
    target[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    clipped = apply_safety_box(target, box)
    assert clipped.outside and clipped.clipped and not clipped.refused
    np.testing.assert_allclose(clipped.target[:3, 3], [1.0, 0.1, 0.2])
    np.testing.assert_array_equal(clipped.target[:3, :3], target[:3, :3])  # orientation kept
    refuse = SafetyBox(box.lower, box.upper, "refuse")
    refused = apply_safety_box(target, refuse)
    assert refused.refused and refused.target is None
    assert apply_safety_box(target, None).target is not None  # no box: nothing changes
    with pytest.raises(ValueError, match="finite 4x4"):
        apply_safety_box(np.full((4, 4), np.nan), box)


def test_joint_commands_outside_are_refused_unless_they_come_back():
    fk = ArmIK("left").fk
    q0 = rig.arm_reset_rad("left")
    step = np.array([0.0, 0.15, 0.0, 0.0, 0.0, 0.0])
    p0, p1, p2 = (fk(q0 + k * step)[:3, 3] for k in (0, 1, 2))
    axis = int(np.argmax(np.abs(p1 - p0)))
    lower, upper = p0 - 2.0, p0 + 2.0
    sign = np.sign(p1[axis] - p0[axis])
    bound = 0.5 * (p0[axis] + p1[axis])  # the box ends between the first two positions
    if sign > 0:
        upper[axis] = bound
    else:
        lower[axis] = bound
    box = SafetyBox(lower, upper, "refuse")
    assert box.distance(p2) > box.distance(p1) > 0  # the second step goes further out
    assert joint_command_allowed(q0, None, box, fk)
    assert not joint_command_allowed(q0 + step, q0, box, fk)  # leaving the box: refused
    assert not joint_command_allowed(q0 + step, None, box, fk)
    assert joint_command_allowed(q0 + step, q0 + 2 * step, box, fk)  # coming back: allowed
    assert joint_command_allowed(q0 + 2 * step, q0, None, fk)  # no box: anything


@pytest.mark.parametrize("mode", ["clip", "refuse"])
def test_arm_controller_keeps_the_tool_inside_its_box(mode):
    side = "left"
    model = arm_model(side)
    q = rig.arm_reset_rad(side)
    p0 = model.fk(q)[:3, 3]
    ceiling = p0[2] + 0.01  # 1 cm above the start; the operator asks for 3 cm
    box = SafetyBox(p0 - 1.0, np.array([p0[0] + 1.0, p0[1] + 1.0, ceiling]), mode)
    arm = ArmTeleop(side, translation_scale=1.0, rate_hz=100.0, safety_box=box)
    r = arm.step(controller(), 1.0, q)
    highest = -np.inf
    for i in range(1, 301):
        r = arm.step(controller(min(0.0001 * i, 0.03)), 1.0, r.q_command)
        highest = max(highest, model.fk(r.q_command)[2, 3])
    assert highest <= ceiling + 1e-6
    if mode == "clip":
        assert arm.counters.box_clipped > 0
        assert highest == pytest.approx(ceiling, abs=1e-3)  # it went up to the ceiling
    else:
        assert arm.counters.box_refused > 0
        assert highest > ceiling - 0.003  # it followed until the target left the box
    # without a box the same motion goes through the ceiling
    free = ArmTeleop(side, translation_scale=1.0, rate_hz=100.0)
    r = free.step(controller(), 1.0, q)
    for i in range(1, 301):
        r = free.step(controller(min(0.0001 * i, 0.03)), 1.0, r.q_command)
    assert model.fk(r.q_command)[2, 3] > ceiling + 0.01


def test_eef_mode_publishes_the_clipped_target():
    side = "right"
    q = rig.arm_reset_rad(side)
    p0 = arm_model(side).fk(q)[:3, 3]
    box = SafetyBox(p0 - 1.0, np.array([p0[0] + 1.0, p0[1] + 1.0, p0[2] + 0.005]))
    arm = ArmTeleop(side, mode="eef", translation_scale=1.0, safety_box=box)
    arm.step(controller(), 1.0, q)
    r = arm.step(controller(0.05), 1.0, q)
    assert r.eef_target[2, 3] == pytest.approx(p0[2] + 0.005)
    assert arm.counters.box_clipped == 1


def test_node_reads_the_box_parameters(graph_context):
    from hato_teleop.arm_ik_controller import ArmIKController

    from hato.graph import Parameter

    node = ArmIKController(parameter_overrides=[
        Parameter("side", value="right"),
        Parameter("safety_box", value=[-0.8, -0.8, 0.05, 0.8, 0.3, 0.9]),
        Parameter("safety_box_mode", value="refuse")])
    try:
        box = node.core.safety_box
        np.testing.assert_array_equal(box.upper, [0.8, 0.3, 0.9])
        assert box.mode == "refuse"
    finally:
        node.destroy_node()
    node = ArmIKController(parameter_overrides=[Parameter("side", value="left")])
    try:
        assert node.core.safety_box is None
    finally:
        node.destroy_node()
    with pytest.raises(ValueError, match="6 values"):
        ArmIKController(parameter_overrides=[Parameter("safety_box", value=[0.1, 0.2])])
