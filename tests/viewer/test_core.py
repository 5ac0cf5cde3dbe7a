"""Conversions of the live view, without middleware or rerun."""

from __future__ import annotations

import numpy as np
import pytest

from hato import rig
from hato.viewer import core


def _touch(finger: str, sensor: int, value: float = 3000.0) -> np.ndarray:
    v = np.full(rig.TOUCH_PER_HAND, 300.0)
    v[rig.FINGERS.index(finger) * rig.TOUCH_PER_FINGER + sensor] = value
    return v


def test_touch_grid_places_each_sensor_where_it_sits():
    # Right hand, seen from above palm-down: thumb on the left, pinky on the right.
    order = core.touch_finger_order("right")
    assert order[0] == "thumb" and order[-1] == "pinky"
    # Sensor 0 is the proximal row, first column; sensor 5 the tip row, second column.
    g = core.touch_grid(_touch("index", 0), "right")
    assert g.shape == (3, 5, 2)
    assert np.argwhere(g == 3000.0).tolist() == [[2, order.index("index"), 0]]
    g = core.touch_grid(_touch("thumb", 5), "right")
    assert np.argwhere(g == 3000.0).tolist() == [[0, 0, 1]]


def test_left_hand_is_the_mirror_image():
    for finger in rig.FINGERS:
        for k in range(rig.TOUCH_PER_FINGER):
            v = _touch(finger, k)
            assert np.array_equal(core.touch_grid(v, "left"), core.touch_grid(v, "right")[:, ::-1, ::-1])


def test_heatmap_cells_gaps_and_scale():
    heat = core.touch_heatmap(_touch("middle", 4), "right")
    n = len(rig.FINGERS)
    assert heat.shape == (3 * core.CELL_PX, n * 2 * core.CELL_PX + (n - 1) * core.GAP_PX)
    assert np.sum(heat == 1.0) == core.CELL_PX ** 2  # one saturated sensor, one cell
    gaps = heat == core.GAP_VALUE
    assert gaps.sum() == (n - 1) * core.GAP_PX * heat.shape[0]
    # Idle readings are near black, a firm contact half-way up the scale.
    assert core.normalise_touch(np.array([200.0]))[0] == 0.0
    assert core.normalise_touch(np.array([rig.TOUCH_CONTACT_THRESHOLD]))[0] == pytest.approx(
        (rig.TOUCH_CONTACT_THRESHOLD - 200) / (2 * rig.TOUCH_CONTACT_THRESHOLD - 200))
    rgb = core.colorize(heat)
    assert rgb.shape == heat.shape + (3,) and rgb.dtype == np.uint8
    assert (rgb[gaps] == 40).all()


def test_touch_rejects_wrong_sizes():
    with pytest.raises(ValueError, match="29 values"):
        core.touch_grid(np.zeros(29), "left")
    with pytest.raises(ValueError, match="sensors per finger"):
        core.touch_grid(np.zeros(30), "left", sensors_per_finger=5)
    with pytest.raises(ValueError, match="side"):
        core.touch_grid(np.zeros(30), "middle")


def test_touch_sums_per_finger_and_hand():
    v = np.arange(rig.TOUCH_PER_HAND, dtype=float)
    sums = core.touch_sums(v)
    assert sums["index"] == sum(range(6)) and sums["thumb"] == sum(range(24, 30))
    assert sums["hand"] == v.sum()


def test_joint_series_by_name_any_order_and_gaps():
    names = rig.arm_joint_names("left")
    msg_names = list(reversed(names)) + ["unrelated_joint"]
    pos = [float(i) for i in range(len(msg_names))]
    series = core.joint_series(msg_names, pos, names)
    assert list(series) == list(rig.ARM_JOINTS)
    assert series["shoulder_pan"] == 5.0 and series["wrist_3"] == 0.0
    # A missing or non-finite joint is left out, never guessed.
    partial = core.joint_series(names[:3], [0.1, float("nan"), 0.3], names)
    assert partial == {"shoulder_pan": 0.1, "elbow": 0.3}
    hand = core.joint_series([], np.linspace(0, 1, 6), rig.hand_joint_names("right"))
    assert list(hand) == list(rig.HAND_JOINTS)
    with pytest.raises(ValueError, match="without names"):
        core.joint_series([], [0.0, 1.0], names)
    with pytest.raises(ValueError, match="names but"):
        core.joint_series(names, [0.0], names)


def test_chunk_to_trajectory_runs_fk_per_step():
    horizon = 4
    actions = np.zeros((horizon, rig.ACTION_DIM))
    sl = rig.action_slices()
    actions[:, sl["left_arm"]] = np.arange(horizon)[:, None] * 0.1
    actions[:, sl["right_hand"]] = 0.5
    calls = []

    def fk(side, q):
        calls.append((side, np.asarray(q).copy()))
        t = np.eye(4)
        t[:3, 3] = [q[0], 1.0 if side == "left" else -1.0, 0.0]
        return t

    traj = core.chunk_to_trajectory(actions.ravel().astype(np.float32), horizon, rig.ACTION_DIM,
                                    17, fk, 0.25)
    assert traj.start_step == 17 and traj.inference_time == 0.25
    assert len(calls) == 2 * horizon
    np.testing.assert_allclose(traj.arm_positions["left"][:, 0], [0.0, 0.1, 0.2, 0.3], atol=1e-6)
    assert (traj.arm_positions["right"][:, 1] == -1.0).all()
    np.testing.assert_allclose(traj.hand["right"], 0.5)


def test_chunk_to_trajectory_with_the_arm_model():
    from hato.robot.model import arm_model
    from hato.viewer.rerun_log import default_fk

    q = rig.arm_reset_rad("left")
    actions = np.zeros((2, rig.ACTION_DIM))
    actions[:, rig.action_slices()["left_arm"]] = q
    traj = core.chunk_to_trajectory(actions.ravel(), 2, rig.ACTION_DIM, 0, default_fk)
    np.testing.assert_allclose(traj.arm_positions["left"][0], arm_model("left").fk(q)[:3, 3])


@pytest.mark.parametrize("data,horizon,dim,match", [
    (np.zeros(24 * 3), 3, 23, "action_dim 23"),
    (np.zeros(24 * 3 - 1), 3, 24, "71 values"),
    (np.zeros(0), 0, 24, "horizon 0"),
    (np.full(24, np.nan), 1, 24, "non-finite"),
])
def test_chunk_rejects_bad_chunks(data, horizon, dim, match):
    with pytest.raises(ValueError, match=match):
        core.chunk_actions(data, horizon, dim)


def test_rate_limiter_decimates_per_stream():
    lim = core.RateLimiter(5.0)
    passed = [t for t in np.arange(0.0, 2.0, 0.01) if lim.ready("a", float(t))]
    assert len(passed) == 10  # 5 Hz over 2 s from a 100 Hz stream
    assert lim.ready("b", 0.015)  # another stream has its own cadence
    assert lim.ready("a", 100.0)  # after a pause the stream restarts at once
    with pytest.raises(ValueError):
        core.RateLimiter(0.0)
