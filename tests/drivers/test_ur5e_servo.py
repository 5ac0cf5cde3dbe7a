"""UR5e servo core against a fake robot: loop, limits, rate limiting, watchdog, reset move."""

from __future__ import annotations

import math
import sys
import threading

import numpy as np
import pytest
from fake_rtde import FakeClock, FakeRTDEControl, FakeRTDEReceive
from hato_drivers.ur5e.servo import (
    ArmServo,
    ArmState,
    CommandRejected,
    ServoConfig,
    axis_angle_to_quaternion,
    connect_rtde,
)

from hato import rig

Q0 = rig.arm_reset_rad("left")


def make(q0=Q0, track=1.0, **cfg):
    clock = FakeClock()
    recv = FakeRTDEReceive(q0)
    ctrl = FakeRTDEControl(clock, recv, track=track)
    events = []
    servo = ArmServo("left", ctrl, recv, ServoConfig(**cfg), clock=clock,
                     on_event=lambda kind, text: events.append((kind, text)))
    return servo, ctrl, recv, clock, events


def stream(servo, target, n=3, gap_cycles=5):
    """Send n commands, running gap_cycles servo periods after each (10 ms at 500 Hz)."""
    sent = []
    for _ in range(n):
        servo.submit(target)
        for _ in range(gap_cycles):
            c = servo.cycle()
            if c is not None:
                sent.append(c)
    return sent


def test_nothing_is_sent_without_a_command_stream():
    servo, ctrl, *_ = make()
    for _ in range(100):
        servo.cycle()
    assert ctrl.servo_calls == [] and servo.state == ArmState.IDLE
    servo.submit(Q0)  # one command is not a stream
    servo.cycle()
    assert ctrl.servo_calls == []


def test_servoj_gets_the_authors_parameters_and_follows_the_newest_target():
    servo, ctrl, recv, clock, events = make(max_joint_velocity=math.pi)
    target = Q0 + 0.001
    stream(servo, target, n=3)
    assert servo.state == ArmState.SERVOING and events[0][0] == "started"
    q, speed, acc, dt, lookahead, gain = ctrl.servo_calls[-1]
    assert (dt, lookahead, gain) == (pytest.approx(1 / 500), 0.2, 100.0)
    np.testing.assert_allclose(q, target)
    # two targets between cycles: only the newest is followed
    servo.submit(Q0 + 0.002)
    servo.submit(Q0 - 0.002)
    servo.cycle()
    np.testing.assert_allclose(ctrl.servo_calls[-1][0], Q0 - 0.002)


def test_per_step_velocity_limit_and_tracking_error_bound():
    servo, ctrl, recv, clock, _ = make(max_joint_velocity=1.0)
    far = Q0.copy()
    far[0] += 0.5
    stream(servo, far, n=3, gap_cycles=1)
    for _ in range(10):
        servo.submit(far)
        servo.cycle()
    qs = np.array([c[0] for c in ctrl.servo_calls])
    steps = np.abs(np.diff(np.vstack([Q0, qs]), axis=0))
    assert steps.max() <= 1.0 / 500 + 1e-12  # 1 rad/s at 500 Hz
    assert qs[-1][0] == pytest.approx(Q0[0] + len(qs) * 0.002)
    assert servo.stats.rate_limited_cycles == len(qs)

    # a robot that does not move: commands never run ahead of it by more than 0.5 rad
    servo, ctrl, recv, clock, _ = make(track=0.0, max_joint_velocity=math.pi)
    for _ in range(400):
        servo.submit(far + 1.0)
        servo.cycle()
    sent = np.array([c[0] for c in ctrl.servo_calls])
    assert np.max(np.abs(sent - Q0)) <= 0.5 + 1e-12


def test_targets_outside_joint_limits_are_clipped_and_bad_ones_rejected():
    q0 = np.array([6.2, 0, 0, 0, 0, 0])
    servo, ctrl, *_ = make(q0=q0)
    beyond = q0.copy()
    beyond[0] = 7.0
    accepted = servo.submit(beyond)
    assert accepted[0] == pytest.approx(2 * math.pi)
    assert servo.stats.clipped_to_limits == 1
    for bad, why in [
        ([np.nan, 0, 0, 0, 0, 0], "non-finite"),
        ([0.0] * 5, "expected 6"),
    ]:
        with pytest.raises(CommandRejected, match=why):
            servo.submit(bad)
    with pytest.raises(CommandRejected, match="lacks joints"):
        servo.submit(np.zeros(6), names=rig.arm_joint_names("right"))
    np.testing.assert_allclose(servo.target, accepted)  # the bad ones changed nothing
    assert servo.stats.rejected == 3
    stream(servo, beyond, n=3)
    assert max(c[0][0] for c in ctrl.servo_calls) <= 2 * math.pi


def test_named_command_is_reordered_to_rig_order():
    servo, *_ = make()
    names = rig.arm_joint_names("left")
    q = servo.submit(Q0[::-1], names=names[::-1])
    np.testing.assert_allclose(q, Q0)


def test_watchdog_stops_once_reports_and_needs_a_fresh_stream():
    servo, ctrl, recv, clock, events = make()
    stream(servo, Q0 + 0.01, n=3)
    n_before = len(ctrl.servo_calls)
    for _ in range(100):  # 200 ms without a command
        servo.cycle()
    assert servo.state == ArmState.HOLDING
    assert ctrl.stop_calls == 1 and servo.stats.watchdog_stops == 1
    kind, text = events[-1]
    assert kind == "watchdog" and "holding" in text
    # it stopped within the 100 ms timeout (+ one period) of the last command
    assert len(ctrl.servo_calls) - n_before <= 0.1 * 500 + 1
    # a single late command does not restart servoing
    servo.submit(Q0 + 0.02)
    for _ in range(60):  # and that single one is then stale again
        servo.cycle()
    servo.submit(Q0 + 0.02)
    servo.cycle()
    assert servo.state == ArmState.HOLDING and ctrl.stop_calls == 1
    recv.q = Q0 + 0.015  # the arm was moved by hand meanwhile
    sent = stream(servo, Q0 + 0.02, n=2)
    assert servo.state == ArmState.SERVOING and events[-1][0] == "resumed"
    # restart from the measured position, not from the last command before the stop
    assert np.max(np.abs(np.asarray(sent[0]) - (Q0 + 0.015))) <= math.pi / 500 + 1e-9


def test_refused_servoj_latches_a_fault_and_stops():
    servo, ctrl, recv, clock, events = make()
    ctrl.refuse_servo = True
    stream(servo, Q0, n=3)
    assert servo.state == ArmState.FAULT and ctrl.stop_calls == 1
    assert events[-1][0] == "fault"
    ctrl.refuse_servo = False
    with pytest.raises(CommandRejected, match="in fault"):
        stream(servo, Q0, n=5)
    for _ in range(10):
        servo.cycle()
    assert ctrl.servo_calls == []  # a fault is not cleared by commands
    with pytest.raises(RuntimeError, match="fault"):
        servo.move_to_reset()


def _fail_getactualq(ctrl, recv):
    recv.fail["getActualQ"] = RuntimeError("RTDE receive connection lost")


def _short_getactualq(ctrl, recv):
    recv.q_length = 5


def _nan_getactualq(ctrl, recv):
    recv.q = recv.q * np.nan


def _fail(method):
    def inject(ctrl, recv):
        ctrl.fail[method] = RuntimeError(f"{method}: RTDE control connection lost")
    return inject


def _break_limits(ctrl, recv, servo):
    servo.config.max_joint_velocity = None  # the limits code itself raises (TypeError)


@pytest.mark.parametrize("inject, match", [
    (_fail("initPeriod"), "initPeriod"),
    (_fail_getactualq, "RTDE receive connection lost"),
    (_short_getactualq, "5 values, expected 6"),
    (_nan_getactualq, "non-finite"),
    (_fail("servoJ"), "servoJ"),
    (_fail("waitPeriod"), "waitPeriod"),
    (_break_limits, "TypeError"),
])
def test_every_failure_of_the_loop_stops_the_servo_and_latches_a_fault(inject, match):
    servo, ctrl, recv, clock, events = make()
    stream(servo, Q0 + 0.001, n=3)
    assert servo.state == ArmState.SERVOING
    stop = threading.Event()
    thread = threading.Thread(target=servo.run, args=(stop,), daemon=True)
    if inject is _break_limits:
        inject(ctrl, recv, servo)
    else:
        inject(ctrl, recv)
    thread.start()  # its first cycle meets the failure (the last command is still fresh)
    thread.join(timeout=10)
    assert not thread.is_alive()  # the loop ended by itself: a fault, not the stop event
    assert not stop.is_set()
    assert servo.state == ArmState.FAULT and servo.stats.faults == 1
    assert ctrl.stop_calls == 1  # servoStop was sent
    kind, text = events[-1]
    assert kind == "fault" and match in text and match in servo.fault_reason
    n_sent = len(ctrl.servo_calls)
    with pytest.raises(CommandRejected, match="in fault"):
        servo.submit(Q0)
    assert servo.stats.refused_in_fault == 1
    servo.cycle()
    assert len(ctrl.servo_calls) == n_sent


def test_a_fault_is_left_only_by_clear_fault_then_a_fresh_stream():
    servo, ctrl, recv, clock, events = make()
    stream(servo, Q0 + 0.001, n=3)
    recv.q_length = 3
    servo.cycle()
    assert servo.state == ArmState.FAULT
    recv.q_length = None
    assert servo.clear_fault() and events[-1][0] == "fault_cleared"
    assert not servo.clear_fault()  # nothing left to clear
    assert servo.state == ArmState.IDLE
    n_sent = len(ctrl.servo_calls)
    servo.submit(Q0)
    servo.cycle()
    assert len(ctrl.servo_calls) == n_sent  # one command is not a stream
    stream(servo, Q0, n=3)
    assert servo.state == ArmState.SERVOING and len(ctrl.servo_calls) > n_sent


def test_a_failure_when_servoing_starts_latches_a_fault():
    servo, ctrl, recv, clock, events = make()
    recv.q_length = 2
    with pytest.raises(CommandRejected, match="cannot start servoing"):
        stream(servo, Q0, n=3)
    assert servo.state == ArmState.FAULT and ctrl.servo_calls == []


def test_failing_servostop_and_movej_are_reported_with_the_fault():
    servo, ctrl, recv, clock, events = make()
    stream(servo, Q0, n=3)
    ctrl.fail["servoJ"] = RuntimeError("gone")
    ctrl.fail["servoStop"] = RuntimeError("also gone")
    ctrl.servoStop = lambda a=10.0: ctrl._maybe_fail("servoStop")
    servo.cycle()
    assert servo.state == ArmState.FAULT and "servoStop failed too" in servo.fault_reason
    servo, ctrl, recv, clock, events = make()
    ctrl.moveJ = lambda *a, **k: (_ for _ in ()).throw(RuntimeError("moveJ timed out"))
    assert not servo.move_to_reset()
    assert servo.state == ArmState.FAULT and "moveJ timed out" in servo.fault_reason


def test_hardware_default_joint_speed_is_conservative_and_may_be_raised_to_rated():
    assert ServoConfig().max_joint_velocity == 1.0
    ServoConfig(max_joint_velocity=math.pi).validate()
    with pytest.raises(ValueError, match="max_joint_velocity"):
        ServoConfig(max_joint_velocity=math.pi + 0.01).validate()
    servo, ctrl, *_ = make()
    far = Q0 + 0.5
    stream(servo, far, n=3, gap_cycles=1)
    for _ in range(20):
        servo.submit(far)
        servo.cycle()
    qs = np.array([c[0] for c in ctrl.servo_calls])
    assert np.abs(np.diff(qs, axis=0)).max() <= 1.0 / 500 + 1e-12


def test_move_to_reset_is_slow_and_goes_to_the_rig_reset_pose():
    servo, ctrl, recv, clock, events = make(q0=np.zeros(6), reset_speed=0.2)
    stream(servo, np.zeros(6), n=3)
    assert servo.move_to_reset()
    q, speed, acc = ctrl.movej_calls[-1]
    np.testing.assert_allclose(q, np.deg2rad([-80, -140, -80, -85, -10, 80]))
    assert speed == 0.2
    assert ctrl.stop_calls == 1  # servoing stopped before the move
    assert servo.state == ArmState.IDLE
    with pytest.raises(ValueError, match="reset speed"):
        ServoConfig(reset_speed=3.0).validate()


@pytest.mark.parametrize(
    "bad, match",
    [
        (dict(lookahead_time=0.5), "lookahead_time"),
        (dict(gain=50), "gain"),
        (dict(frequency_hz=1000), "frequency"),
        (dict(max_joint_velocity=10.0), "max_joint_velocity"),
        (dict(watchdog_timeout_s=0.001), "watchdog_timeout"),
        (dict(dt=float("nan")), "finite"),
    ],
)
def test_bad_parameters_are_refused_by_name(bad, match):
    with pytest.raises(ValueError, match=match):
        ServoConfig(**bad).validate()


def test_read_gives_measurement_and_refuses_non_finite_data():
    servo, ctrl, recv, *_ = make()
    r = servo.read()
    np.testing.assert_allclose(r.q, Q0)
    np.testing.assert_allclose(r.tcp_pose, recv.tcp_pose)
    recv.qd = np.array([np.nan, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="non-finite"):
        servo.read()


def test_run_loop_in_a_thread_stops_cleanly():
    servo, ctrl, recv, clock, _ = make()
    stop = threading.Event()
    t = threading.Thread(target=servo.run, args=(stop,))
    t.start()
    for _ in range(5):
        servo.submit(Q0)
    stop.set()
    t.join(timeout=5)
    assert not t.is_alive()


def _quat_to_matrix(q):
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def test_axis_angle_to_quaternion():
    np.testing.assert_allclose(axis_angle_to_quaternion([0, 0, math.pi / 2]),
                               [0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)])
    np.testing.assert_allclose(axis_angle_to_quaternion([0, 0, 0]), [0, 0, 0, 1])
    rng = np.random.default_rng(0)
    for _ in range(20):
        r = rng.normal(size=3)
        angle = np.linalg.norm(r)
        k = r / angle
        kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        rodrigues = np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx
        q = axis_angle_to_quaternion(r)
        assert np.linalg.norm(q) == pytest.approx(1.0)
        np.testing.assert_allclose(_quat_to_matrix(q), rodrigues, atol=1e-12)


def test_missing_ur_rtde_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "rtde_control", None)
    with pytest.raises(ImportError, match=r"pip install '\.\[hw\]'"):
        connect_rtde("192.168.1.10")
