"""IK accuracy, limits, failure handling and the command safety limits of the arm controller."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hato_teleop.arm_control import ArmTeleop
from hato_teleop.ik import ArmIK
from hato_teleop.mapping import pose_error

from hato import rig
from hato.robot.model import arm_model


@pytest.mark.parametrize("side", rig.SIDES)
def test_ik_reaches_targets_seeded_near_the_solution(side):
    ik, model = ArmIK(side), arm_model(side)
    rng = np.random.default_rng(7)
    ok = 0
    for _ in range(200):
        q = rng.uniform(-math.pi, math.pi, 6)
        target = model.fk(q)
        res = ik.solve(target, q + rng.uniform(-0.05, 0.05, 6))
        pe, re = pose_error(model.fk(res.q), target)  # checked with the shared model's own FK
        ok += res.success and pe < 1e-3 and re < 0.01
        if res.success:
            assert pe < 1e-3 and re < 0.01
    assert ok >= 198


def test_ik_respects_joint_limits():
    lower = np.full(6, -2.0 * math.pi)
    upper = np.full(6, 2.0 * math.pi)
    lower[0], upper[0] = -0.5, 0.5  # a tight pan range
    ik = ArmIK("left", lower=lower, upper=upper)
    model = arm_model("left")
    q = np.array([0.4, -1.2, 1.3, -1.5, -1.4, 0.3])
    # A target that needs pan = 0.9: outside the range, the solver stays inside and fails.
    q_out = q.copy()
    q_out[0] = 0.9
    res = ik.solve(model.fk(q_out), q)
    assert not res.success
    assert np.all(res.q >= lower - 1e-12) and np.all(res.q <= upper + 1e-12)
    # One that needs pan = 0.45 is reached.
    q_in = q.copy()
    q_in[0] = 0.45
    assert ik.solve(model.fk(q_in), q).success


def test_ik_rejects_non_finite_and_unreachable():
    ik, model = ArmIK("right"), arm_model("right")
    q = rig.arm_reset_rad("right")
    t = model.fk(q)
    t[1, 3] = math.nan
    assert not ik.solve(t, q).success
    t = model.fk(q)
    t[:3, 3] = [3.0, 0.0, 0.0]  # 3 m away: beyond the 0.85 m reach
    res = ik.solve(t, q)
    assert not res.success and res.pos_err > 1.0
    assert not ik.solve(model.fk(q), [math.inf] * 6).success


def test_delta_mode_step_reduces_error():
    ik, model = ArmIK("left"), arm_model("left")
    q = rig.arm_reset_rad("left")
    target = model.fk(q)
    target[:3, 3] += [0.01, -0.005, 0.008]
    q1 = ik.delta(target, q)
    e0 = pose_error(model.fk(q), target)[0]
    e1 = pose_error(model.fk(q1), target)[0]
    assert e1 < 0.05 * e0


def engaged_controller(dz: float = 0.0) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = [0.0, -1.2 - dz, 0.0]  # the Quest stream's y points down
    return t


def test_arm_teleop_follows_controller_through_ik():
    arm = ArmTeleop("left", mode="ik", translation_scale=1.0, rate_hz=100.0)
    model = arm_model("left")
    q = rig.arm_reset_rad("left")
    r = arm.step(engaged_controller(), 1.0, q)
    np.testing.assert_allclose(r.q_command, q)  # engaging: no motion
    z0 = model.fk(q)[2, 3]
    for i in range(1, 101):  # 2 cm up over one second
        r = arm.step(engaged_controller(0.0002 * i), 1.0, r.q_command)
    assert model.fk(r.q_command)[2, 3] == pytest.approx(z0 + 0.02, abs=1e-3)
    assert arm.counters.ik_failures == 0


def test_arm_holds_while_released_and_does_not_jump_on_reengage():
    arm = ArmTeleop("right", translation_scale=1.0)
    q = rig.arm_reset_rad("right")
    r = arm.step(engaged_controller(), 0.0, q)
    np.testing.assert_allclose(r.q_command, q)
    for dz in (0.1, -0.2, 0.3):  # released: the controller wanders, the command does not move
        r = arm.step(engaged_controller(dz), 0.1, q)
        np.testing.assert_allclose(r.q_command, q)
        assert not r.engaged
    r = arm.step(engaged_controller(0.3), 0.8, q)  # engage at the wandered pose
    assert r.engaged
    np.testing.assert_allclose(r.q_command, q)


def test_ik_failure_keeps_last_command_and_counts():
    arm = ArmTeleop("left", translation_scale=1.0)
    q = rig.arm_reset_rad("left")
    arm.step(engaged_controller(), 1.0, q)
    good = arm.step(engaged_controller(0.001), 1.0, q).q_command
    r = arm.step(engaged_controller(2.5), 1.0, good)  # 2.5 m up: unreachable
    np.testing.assert_allclose(r.q_command, good)
    assert arm.counters.ik_failures == 1 and not r.moved
    # Back in reach, it moves again.
    r = arm.step(engaged_controller(0.002), 1.0, good)
    assert r.moved and arm.counters.ik_failures == 1


def test_non_finite_controller_sample_is_rejected():
    arm = ArmTeleop("left")
    q = rig.arm_reset_rad("left")
    arm.step(engaged_controller(), 1.0, q)
    bad = engaged_controller(0.01)
    bad[0, 0] = math.nan
    r = arm.step(bad, 1.0, q)
    np.testing.assert_allclose(r.q_command, q)
    assert arm.counters.rejected_inputs == 1
    r = arm.step(engaged_controller(), math.inf, q)
    np.testing.assert_allclose(r.q_command, q)
    assert arm.counters.rejected_inputs == 2


def test_velocity_limit_bounds_every_step():
    vmax, rate = 0.5, 100.0
    arm = ArmTeleop("right", translation_scale=1.0, max_joint_velocity=vmax, rate_hz=rate)
    q = rig.arm_reset_rad("right")
    arm.step(engaged_controller(), 1.0, q)
    # One wild sample: the controller jumps 20 cm (still reachable).
    prev = q.copy()
    steps = []
    for _ in range(30):
        r = arm.step(engaged_controller(0.1), 1.0, prev)
        steps.append(np.max(np.abs(r.q_command - prev)))
        prev = r.q_command
    assert max(steps) <= vmax / rate + 1e-12
    assert arm.counters.velocity_limited > 0
    # ... and the arm does get there in the end (the limit slows, it does not block).
    for _ in range(400):
        r = arm.step(engaged_controller(0.1), 1.0, prev)
        prev = r.q_command
    z = arm_model("right").fk(prev)[2, 3]
    assert z == pytest.approx(arm_model("right").fk(q)[2, 3] + 0.1, abs=2e-3)


def test_eef_mode_publishes_target_pose_not_joints():
    arm = ArmTeleop("left", mode="eef", translation_scale=2.0)
    q = rig.arm_reset_rad("left")
    arm.step(engaged_controller(), 1.0, q)
    r = arm.step(engaged_controller(0.01), 1.0, q)
    assert r.q_command is None
    assert r.eef_target[2, 3] == pytest.approx(arm_model("left").fk(q)[2, 3] + 0.02)


def test_bad_parameters_are_clear_errors():
    with pytest.raises(ValueError, match="mode"):
        ArmTeleop("left", mode="joint")
    with pytest.raises(ValueError, match="max_joint_velocity"):
        ArmTeleop("left", max_joint_velocity=10.0)
    with pytest.raises(ValueError, match="rate_hz"):
        ArmTeleop("left", rate_hz=0.0)


def test_released_arm_moved_elsewhere_is_held_where_it_is_not_dragged_back():
    arm = ArmTeleop("left")
    q = rig.arm_reset_rad("left")
    arm.step(engaged_controller(), 0.0, q)
    # The arm was put somewhere else (a sim reset to another pose) while released.
    q_far = q + np.array([0.6, -0.4, 0.0, 0.3, 0.0, 0.0])
    r = arm.step(engaged_controller(), 0.0, q_far)
    np.testing.assert_allclose(r.q_command, q_far)
    assert arm.counters.resyncs == 1
    # A small tracking lag is not a reason to move the held command.
    r = arm.step(engaged_controller(), 0.0, q_far + 0.02)
    np.testing.assert_allclose(r.q_command, q_far)
