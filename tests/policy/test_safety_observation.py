"""Limits on policy output, and observation assembly and encoding, without any graph."""

from __future__ import annotations

import numpy as np
import pytest
from hato_policy.safety import ActionGuard, Limits, check_chunk

from hato import rig
from hato_policy import observation as ob

SL = rig.action_slices()


def reset_action() -> np.ndarray:
    a = np.zeros(rig.ACTION_DIM)
    for s in rig.SIDES:
        a[SL[f"{s}_arm"]] = rig.arm_reset_rad(s)
        a[SL[f"{s}_hand"]] = rig.HAND_RESET_NORM
    return a


def test_a_valid_chunk_passes_and_hands_slightly_out_of_range_are_clipped():
    c = np.tile(reset_action(), (16, 1))
    c[3, SL["left_hand"].start] = 1.03
    out = check_chunk(c)
    assert out[3, SL["left_hand"].start] == 1.0
    np.testing.assert_array_equal(out[0], reset_action())


@pytest.mark.parametrize("what,match", [("nan", "non-finite"), ("arm", "left arm joints"),
                                        ("hand", "right hand values"), ("shape", "shape")])
def test_bad_chunks_are_refused_naming_the_problem(what, match):
    c = np.tile(reset_action(), (16, 1))
    if what == "nan":
        c[5, 7] = np.nan
    elif what == "arm":
        c[2, SL["left_arm"].start] = 7.0  # beyond 2 pi
    elif what == "hand":
        c[2, SL["right_hand"].start] = 1.5
    else:
        c = c[:, :20]
    with pytest.raises(ValueError, match=match):
        check_chunk(c)


def test_guard_limits_speed_and_distance_from_the_measured_joints():
    limits = Limits(max_joint_velocity=1.0, max_deviation=0.5, hand_max_rate=1.0)
    g = ActionGuard(limits, dt=0.1)
    measured = reset_action()
    g.hold(measured)
    target = measured.copy()
    target[SL["left_arm"].start] += 1.0  # 1 rad in one 0.1 s step
    target[SL["right_hand"].start] = 1.0  # from 0 to 1 in one step
    out = g.limit(target, measured)
    assert out[SL["left_arm"].start] == pytest.approx(measured[SL["left_arm"].start] + 0.1)
    assert out[SL["right_hand"].start] == pytest.approx(0.1)
    assert g.limited == 1
    # the arm lags far behind: never more than max_deviation ahead of it
    lagging = measured.copy()
    for _ in range(10):
        out = g.limit(target, lagging)
    assert out[SL["left_arm"].start] == pytest.approx(lagging[SL["left_arm"].start] + 0.5)
    # a reachable target passes unchanged
    g2 = ActionGuard(limits, dt=0.1)
    g2.hold(measured)
    small = measured.copy()
    small[0] += 0.05
    np.testing.assert_allclose(g2.limit(small, measured), small)
    assert g2.limited == 0


def test_guard_refuses_bad_parameters():
    with pytest.raises(ValueError, match="UR5e rating"):
        ActionGuard(Limits(max_joint_velocity=10.0), 0.1)
    with pytest.raises(ValueError, match="period"):
        ActionGuard(Limits(), 0.0)


SPEC = ob.ObservationSpec(("eef_pose", "hand_joints", "touch", "rgb_head", "depth_left_wrist"),
                          (24, 32))


def fill(readings: ob.RigReadings, t: float) -> None:
    for s in rig.SIDES:
        readings.set(f"{s}_eef_pose", np.arange(6.0), t)
        readings.set(f"{s}_hand_joints", np.full(6, 55.0), t)
        readings.set(f"{s}_touch", np.full(30, 300.0), t)
        readings.set(f"{s}_arm_joints", rig.arm_reset_rad(s), t)
    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[:, 32:] = 200
    for c in rig.CAMERAS:
        readings.set(f"rgb_{c}", rgb, t)
        readings.set(f"depth_{c}", np.full((48, 64), 700, np.uint16), t)


def test_assembly_names_what_is_missing_or_stale():
    r = ob.RigReadings()
    with pytest.raises(ob.MissingObservation, match="left_eef_pose"):
        r.assemble(SPEC, 0.0)
    fill(r, 0.0)
    r.set("right_touch", np.full(30, 1.0), 10.0)
    with pytest.raises(ob.MissingObservation, match=r"rgb_head \(10.00 s old\)"):
        r.assemble(SPEC, 10.0)
    fill(r, 10.0)
    obs = r.assemble(SPEC, 10.2)
    assert obs["eef_pose"].shape == (12,) and obs["touch"].shape == (60,)
    m = r.measured_action()
    np.testing.assert_allclose(m[SL["left_hand"]], 55.0 / rig.HAND_UPPER_DEG)


def test_encode_decode_round_trip_resizes_images_and_keeps_the_prefix():
    r = ob.RigReadings()
    fill(r, 0.0)
    obs = r.assemble(SPEC, 0.0)
    prefix = np.tile(reset_action(), (3, 1)).astype(np.float32)
    msg = ob.encode(42, obs, SPEC, prefix)
    assert list(msg.camera_names) == ["left_wrist", "head"]
    step, back, p = ob.decode(msg, SPEC)
    assert step == 42
    assert set(back) == set(SPEC.fields)
    assert back["rgb_head"].shape == (24, 32, 3) and back["rgb_head"][0, 31, 0] == 200
    assert back["depth_left_wrist"].shape == (24, 32)
    assert back["depth_left_wrist"].dtype == np.uint16
    np.testing.assert_array_equal(p, prefix)
    np.testing.assert_array_equal(back["hand_joints"], obs["hand_joints"])


def test_decode_names_a_missing_or_misshaped_field():
    r = ob.RigReadings()
    fill(r, 0.0)
    msg = ob.encode(1, r.assemble(SPEC, 0.0), SPEC)
    wider = ob.ObservationSpec(SPEC.fields + ("rgb_right_wrist",), (24, 32))
    with pytest.raises(ValueError, match="rgb_right_wrist missing"):
        ob.decode(msg, wider)
    msg.touch = np.zeros(59, np.float32)
    with pytest.raises(ValueError, match="touch has 59 values"):
        ob.decode(msg, SPEC)


def test_inpaint_prefix_length_is_latency_in_steps_plus_one():
    assert ob.inpaint_prefix_length(0.0, 10.0, 16) == 1
    assert ob.inpaint_prefix_length(0.25, 10.0, 16) == 4
    assert ob.inpaint_prefix_length(0.3, 10.0, 16) == 4
    assert ob.inpaint_prefix_length(9.0, 10.0, 16) == 15
    assert ob.inpaint_prefix_length(float("nan"), 10.0, 16) == 1
