"""Grip and thumbstick -> hand joint targets, at the ends and the middle of each range."""

from __future__ import annotations

import numpy as np
import pytest
from hato_teleop.hand_mapping import HandMapper


def deg(m: HandMapper, grip, stick):
    return np.rad2deg(m.joint_targets(grip, stick))


def test_absolute_mapping_ends_and_middle():
    m = HandMapper("absolute")
    # Released grip, centred stick: fingers at the 5 degree floor, thumb mid range.
    np.testing.assert_allclose(deg(m, 0.0, (0, 0)), [5, 5, 5, 5, 47.5, 62.5])
    # Full grip, stick up-right: fingers at 110, thumb flexed 90, rotated 120.
    np.testing.assert_allclose(deg(m, 1.0, (1, 1)), [110, 110, 110, 110, 90, 120])
    # Half grip, stick down-left: fingers half way, thumb at the floor.
    np.testing.assert_allclose(deg(m, 0.5, (-1, -1)), [57.5] * 4 + [5, 5])


def test_grip_range_parameter_limits_the_fingers_only():
    m = HandMapper("absolute", grip_range=75.0)
    np.testing.assert_allclose(deg(m, 1.0, (1, 1)), [75, 75, 75, 75, 90, 120])
    np.testing.assert_allclose(deg(m, 0.5, (0, 0))[:4], [40.0] * 4)


def test_relative_mapping_integrates_and_holds():
    m = HandMapper("relative")
    np.testing.assert_allclose(deg(m, 0.0, (0, 0))[4:], [47.5, 62.5])  # starts at 0.5
    d = deg(m, 0.0, (0.0, 1.0))  # stick up once: flexor 0.6
    assert d[4] == pytest.approx(5 + 0.6 * 85) and d[5] == pytest.approx(62.5)
    d = deg(m, 0.0, (0.0, 0.0))  # let go: the thumb stays
    assert d[4] == pytest.approx(5 + 0.6 * 85)
    for _ in range(10):
        d = deg(m, 0.0, (0.0, 1.0))
    assert d[4] == pytest.approx(90.0)  # saturates at the top
    for _ in range(20):
        d = deg(m, 0.0, (-1.0, 0.0))
    assert d[5] == pytest.approx(5.0)  # rotator at the floor
    m.reset()
    np.testing.assert_allclose(deg(m, 0.0, (0, 0))[4:], [47.5, 62.5])


def test_outputs_never_leave_the_hardware_range():
    m = HandMapper("relative")
    rng = np.random.default_rng(3)
    for _ in range(300):
        d = deg(m, rng.uniform(-1, 2), rng.uniform(-3, 3, 2))
        assert np.all(d >= 5.0 - 1e-9) and np.all(d <= np.array([110] * 4 + [90, 120]) + 1e-9)


def test_bad_inputs_are_clear_errors():
    with pytest.raises(ValueError, match="mapping"):
        HandMapper("joystick")
    with pytest.raises(ValueError, match="grip_range"):
        HandMapper(grip_range=150.0)
    m = HandMapper()
    with pytest.raises(ValueError, match="non-finite"):
        m.command(float("nan"), (0, 0))
    with pytest.raises(ValueError, match="2 values"):
        m.command(0.5, (0, 0, 0))
