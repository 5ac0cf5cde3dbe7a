"""UR5e servo core: follows the newest joint target with servoJ, with limits and a watchdog.

The RTDE control and receive interfaces are injected (anything shaped like ur_rtde's
``RTDEControlInterface`` / ``RTDEReceiveInterface``), so the loop, the checks and the watchdog run
in tests against a fake robot. Nothing reaches ``servoJ`` unchecked:

* a target is refused if it has the wrong joints or a non-finite value, and clipped to the rig's
  joint limits;
* the command sent each period moves from the previous one by at most ``max_joint_velocity * period``
  per joint, and never more than ``max_tracking_error`` from the measured position;
* if no target arrives for ``watchdog_timeout_s`` the arm is stopped (``servoStop``) and holds; it
  resumes only after ``resume_after`` fresh targets arrive, each within the watchdog time of the
  previous one, starting again from the measured position;
* any failure inside the loop (an exception from ``initPeriod``, ``getActualQ``, ``servoJ`` or the
  limits code, a measurement of the wrong length or a non-finite one, a refused ``servoJ``) stops
  the servo (``servoStop``) and latches a fault: every command is refused until
  :meth:`ArmServo.clear_fault` (or a restart of the driver).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

import numpy as np

from hato import rig

# Limits of the servoj arguments in URScript.
LOOKAHEAD_RANGE = (0.03, 0.2)
GAIN_RANGE = (100.0, 2000.0)
MAX_FREQUENCY_HZ = 500.0  # e-series RTDE rate
MAX_RESET_SPEED = 1.0  # rad/s: "slow" is enforced, not just advised
# Default joint speed cap of the sent targets: conservative for a first day on a real arm. The
# max_joint_velocity parameter may raise it up to the rated speed (rig.ARM_MAX_VELOCITY, pi rad/s).
DEFAULT_MAX_JOINT_VELOCITY = 1.0  # rad/s


class CommandRejected(ValueError):
    """A joint target that was not accepted; the message says why."""


class ArmState(StrEnum):
    IDLE = "idle"  # no command stream yet (or after a reset move)
    SERVOING = "servoing"
    HOLDING = "holding"  # stopped by the watchdog, waiting for a fresh command stream
    FAULT = "fault"  # the loop failed or the controller refused a command; needs clear_fault
    RESETTING = "resetting"


@dataclass
class ServoConfig:
    """servoJ parameters (defaults: the authors' values) and the safety limits."""

    frequency_hz: float = 500.0
    dt: float = 1.0 / 500.0  # servoJ "time": how long each command is valid
    lookahead_time: float = 0.2
    gain: float = 100.0
    speed: float = 0.5  # servoJ speed/acceleration: not used by the controller, but required
    acceleration: float = 0.5
    watchdog_timeout_s: float = 0.1
    max_joint_velocity: float = DEFAULT_MAX_JOINT_VELOCITY  # rad/s, every joint
    max_tracking_error: float = 0.5  # rad, the authors' per-step safety clip
    resume_after: int = 3
    reset_speed: float = 0.3  # rad/s for move_to_reset
    reset_acceleration: float = 0.5  # rad/s^2

    @property
    def period(self) -> float:
        return 1.0 / self.frequency_hz

    def validate(self) -> ServoConfig:
        def need(ok: bool, msg: str) -> None:
            if not ok:
                raise ValueError(msg)

        vals = {k: float(v) for k, v in self.__dict__.items() if k != "resume_after"}
        need(all(math.isfinite(v) for v in vals.values()), f"servo parameters must be finite: {vals}")
        need(0 < self.frequency_hz <= MAX_FREQUENCY_HZ,
             f"frequency must be in (0, {MAX_FREQUENCY_HZ}] Hz, got {self.frequency_hz}")
        need(0.002 <= self.dt <= 0.1, f"dt must be in [0.002, 0.1] s, got {self.dt}")
        need(LOOKAHEAD_RANGE[0] <= self.lookahead_time <= LOOKAHEAD_RANGE[1],
             f"lookahead_time must be in {LOOKAHEAD_RANGE} s, got {self.lookahead_time}")
        need(GAIN_RANGE[0] <= self.gain <= GAIN_RANGE[1],
             f"gain must be in {GAIN_RANGE}, got {self.gain}")
        need(self.watchdog_timeout_s > 2 * self.period,
             f"watchdog_timeout must exceed two servo periods, got {self.watchdog_timeout_s} s")
        vmax = float(rig.ARM_MAX_VELOCITY.min())
        need(0 < self.max_joint_velocity <= vmax,
             f"max_joint_velocity must be in (0, {vmax:.3f}] rad/s, got {self.max_joint_velocity}")
        need(self.max_tracking_error > 0, "max_tracking_error must be positive")
        need(int(self.resume_after) >= 1, "resume_after must be at least 1")
        need(0 < self.reset_speed <= MAX_RESET_SPEED,
             f"reset speed must be in (0, {MAX_RESET_SPEED}] rad/s, got {self.reset_speed}")
        need(self.reset_acceleration > 0, "reset acceleration must be positive")
        return self


@dataclass(frozen=True)
class ArmReading:
    q: np.ndarray  # rad
    qd: np.ndarray  # rad/s
    tcp_pose: np.ndarray  # x, y, z (m), rx, ry, rz (axis-angle, rad) in the arm base frame


@dataclass
class ServoStats:
    cycles: int = 0
    servo_commands: int = 0
    accepted: int = 0
    rejected: int = 0
    clipped_to_limits: int = 0
    rate_limited_cycles: int = 0
    watchdog_stops: int = 0
    overruns: int = 0
    faults: int = 0
    refused_in_fault: int = 0  # commands refused because a fault is latched
    events: deque[str] = field(default_factory=lambda: deque(maxlen=100))  # newest kinds


class ArmServo:
    """One arm's servo loop; :meth:`submit` from any thread, :meth:`cycle` from the loop thread."""

    def __init__(
        self,
        side: str,
        control: Any,
        receive: Any,
        config: ServoConfig | None = None,
        *,
        clock: Callable[[], float] = time.monotonic,
        on_event: Callable[[str, str], None] | None = None,
    ) -> None:
        self.side = rig.check_side(side)
        self.names = rig.arm_joint_names(side)
        self.control = control
        self.receive = receive
        self.config = (config or ServoConfig()).validate()
        self.clock = clock
        self.on_event = on_event
        self.stats = ServoStats()
        self.state = ArmState.IDLE
        self._lock = threading.Lock()
        self._target: np.ndarray | None = None
        self._last_arrival = -math.inf
        self._streak = 0
        self._last_sent: np.ndarray | None = None
        self._stop_time = -math.inf
        self.fault_reason: str | None = None

    # --- input ------------------------------------------------------------------------------
    def submit(self, positions: Sequence[float], names: Sequence[str] = ()) -> np.ndarray:
        """Accept a joint target (rad); returns it as it will be followed (limits applied)."""
        try:
            q = self._check_target(positions, names)
        except CommandRejected:
            self.stats.rejected += 1
            raise
        now = self.clock()
        with self._lock:
            if self.state == ArmState.FAULT:
                self.stats.refused_in_fault += 1
                raise CommandRejected(f"{self.side} arm is in fault ({self.fault_reason}); "
                                      "commands are refused until the fault is cleared")
            fresh = now - self._last_arrival <= self.config.watchdog_timeout_s
            self._streak = self._streak + 1 if fresh else 1
            self._last_arrival = now
            self._target = q
            self.stats.accepted += 1
            if self.state in (ArmState.IDLE, ArmState.HOLDING):
                if self._streak >= self.config.resume_after:
                    self._start_servo_locked()
        return q.copy()

    def _check_target(self, positions: Sequence[float], names: Sequence[str]) -> np.ndarray:
        q = np.asarray(positions, dtype=float).reshape(-1)
        if len(names):
            if len(names) != q.size:
                raise CommandRejected(f"arm command has {len(names)} names but {q.size} positions")
            index = {n: i for i, n in enumerate(names)}
            missing = [n for n in self.names if n not in index]
            if missing:
                raise CommandRejected(f"arm command lacks joints {missing} (got {list(names)})")
            q = np.array([q[index[n]] for n in self.names])
        elif q.size != rig.ARM_DOF:
            raise CommandRejected(f"arm command has {q.size} positions, expected {rig.ARM_DOF}")
        if not np.all(np.isfinite(q)):
            raise CommandRejected(f"arm command contains a non-finite position: {q.tolist()}")
        clipped = np.clip(q, rig.ARM_LOWER, rig.ARM_UPPER)
        if np.any(clipped != q):
            self.stats.clipped_to_limits += 1
        return clipped

    def _start_servo_locked(self) -> None:
        try:
            q = self._measured_q()
        except Exception as e:  # noqa: BLE001 - whatever the robot link raised: stop and say so
            self._fault_locked(f"cannot start servoing: {type(e).__name__}: {e}")
            raise CommandRejected(f"{self.side} arm: {self.fault_reason}") from e
        self._last_sent = q
        previous = self.state
        self.state = ArmState.SERVOING
        self._event("resumed" if previous == ArmState.HOLDING else "started",
                    f"{self.side} arm following joint commands")

    def _measured_q(self) -> np.ndarray:
        """The measured joints; ValueError for a reading of the wrong length or a non-finite one
        (never used to build a command)."""
        q = np.asarray(self.receive.getActualQ(), dtype=float).reshape(-1)
        if q.shape != (rig.ARM_DOF,):
            raise ValueError(f"getActualQ returned {q.size} values, expected {rig.ARM_DOF}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"non-finite joint measurement {q.tolist()}")
        return q

    def _event(self, kind: str, text: str) -> None:
        self.stats.events.append(kind)
        if self.on_event is not None:
            try:
                self.on_event(kind, text)
            except Exception:  # noqa: BLE001 - a failing reporter must not stop the safety path
                pass

    # --- the loop -----------------------------------------------------------------------------
    def cycle(self) -> np.ndarray | None:
        """One servo period inside initPeriod/waitPeriod; returns the command sent, if any.

        Never raises: any failure in the period stops the servo and latches a fault."""
        try:
            t_start = self.control.initPeriod()
            began = self.clock()
            try:
                return self._cycle_body()
            finally:
                self.stats.cycles += 1
                self.control.waitPeriod(t_start)
                if self.clock() - began > 1.5 * self.config.period:
                    self.stats.overruns += 1
        except Exception as e:  # noqa: BLE001 - any failure of the loop must stop the arm
            self.fault(f"servo loop failed: {type(e).__name__}: {e}")
            return None

    def _cycle_body(self) -> np.ndarray | None:
        cfg = self.config
        with self._lock:
            if self.state != ArmState.SERVOING:
                return None
            now = self.clock()
            if now - self._last_arrival > cfg.watchdog_timeout_s:
                self._hold_locked(now)
                return None
            target = self._target
            last = self._last_sent
        try:
            q_meas = self._measured_q()
        except ValueError as e:  # a bad measurement: never build a command on it
            self.fault(str(e))
            return None
        step = cfg.max_joint_velocity * cfg.period
        cmd = last + np.clip(target - last, -step, step)
        if np.any(np.abs(target - last) > step):
            self.stats.rate_limited_cycles += 1
        cmd = np.clip(cmd, q_meas - cfg.max_tracking_error, q_meas + cfg.max_tracking_error)
        cmd = np.clip(cmd, rig.ARM_LOWER, rig.ARM_UPPER)
        if cmd.shape != (rig.ARM_DOF,) or not np.all(np.isfinite(cmd)):
            self.fault(f"limits produced an invalid command {cmd.tolist()}")
            return None
        ok = self.control.servoJ(
            cmd.tolist(), cfg.speed, cfg.acceleration, cfg.dt, cfg.lookahead_time, cfg.gain
        )
        if ok is False:
            with self._lock:
                self._fault_locked("the controller refused servoJ (protective stop or program "
                                   "not running?)")
            return None
        with self._lock:
            self._last_sent = cmd
        self.stats.servo_commands += 1
        return cmd

    def _hold_locked(self, now: float) -> None:
        self.control.servoStop()
        self.state = ArmState.HOLDING
        self._stop_time = now
        self._streak = 0
        self.stats.watchdog_stops += 1
        self._event("watchdog", f"{self.side} arm: no joint command for "
                    f"{(now - self._last_arrival) * 1000:.0f} ms, holding (servoStop)")

    def fault(self, why: str) -> None:
        """Stop servoing and latch a fault (from any thread)."""
        with self._lock:
            self._fault_locked(why)

    def _fault_locked(self, why: str) -> None:
        if self.state == ArmState.FAULT:
            return  # latched already: the first reason stands
        try:
            self.control.servoStop()
        except Exception as e:  # noqa: BLE001 - report it with the fault, stay in fault
            why = f"{why}; servoStop failed too: {type(e).__name__}: {e}"
        self.state = ArmState.FAULT
        self.fault_reason = why
        self._streak = 0
        self.stats.faults += 1
        self._event("fault", f"{self.side} arm: {why}")

    def clear_fault(self) -> bool:
        """Leave a latched fault (the operator has checked the arm); servoing starts again only
        after a fresh command stream, from the measured position. False if there was no fault."""
        with self._lock:
            if self.state != ArmState.FAULT:
                return False
            was = self.fault_reason
            self.state, self.fault_reason, self._streak = ArmState.IDLE, None, 0
            self._last_arrival = -math.inf
        self._event("fault_cleared", f"{self.side} arm: fault cleared (was: {was}); waiting for "
                    "a fresh command stream")
        return True

    def run(self, stop: threading.Event) -> None:
        """Run cycles until ``stop`` is set (then stop servoing) or a fault is latched (the loop
        ends; :meth:`clear_fault` and a new ``run`` continue)."""
        try:
            while not stop.is_set() and self.state != ArmState.FAULT:
                self.cycle()
        except BaseException as e:  # not even KeyboardInterrupt leaves the arm servoing
            self.fault(f"servo loop stopped: {type(e).__name__}: {e}")
            raise
        if self.state != ArmState.FAULT:
            self.hold()

    def hold(self) -> None:
        """Stop servoing now (shutdown, or before another motion)."""
        with self._lock:
            if self.state == ArmState.SERVOING:
                self.state = ArmState.IDLE
                self._streak = 0
                try:
                    self.control.servoStop()
                except Exception as e:  # noqa: BLE001
                    self._fault_locked(f"servoStop failed: {type(e).__name__}: {e}")
            self._streak = 0

    # --- reset move ---------------------------------------------------------------------------
    def move_to_reset(self) -> bool:
        """Move slowly (moveJ, blocking) to the authors' reset pose; servoing restarts only
        after a fresh command stream."""
        q = rig.arm_reset_rad(self.side)
        with self._lock:
            if self.state == ArmState.FAULT:
                raise RuntimeError(f"{self.side} arm is in fault; not moving to reset")
            if self.state == ArmState.SERVOING:
                self.control.servoStop()
            self.state = ArmState.RESETTING
            self._streak = 0
        self._event("reset", f"{self.side} arm moving to the reset pose at "
                    f"{self.config.reset_speed} rad/s")
        try:
            ok = self.control.moveJ(q.tolist(), self.config.reset_speed,
                                    self.config.reset_acceleration)
        except Exception as e:  # noqa: BLE001 - the arm must not be left to guess
            ok, why = False, f"moveJ to the reset pose failed: {type(e).__name__}: {e}"
        else:
            why = "moveJ to the reset pose failed"
        with self._lock:
            self._streak = 0  # commands sent during the move do not count as a fresh stream
            self.state = ArmState.IDLE
            if ok is False:
                self._fault_locked(why)
        return ok is not False

    # --- observation --------------------------------------------------------------------------
    def read(self) -> ArmReading:
        """Measured joints, velocities and TCP pose; ValueError if the robot sends non-finite data."""
        q = np.asarray(self.receive.getActualQ(), dtype=float)
        qd = np.asarray(self.receive.getActualQd(), dtype=float)
        pose = np.asarray(self.receive.getActualTCPPose(), dtype=float)
        if q.shape != (6,) or qd.shape != (6,) or pose.shape != (6,):
            raise ValueError("RTDE receive returned wrong-sized data")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.all(np.isfinite(pose))):
            raise ValueError("RTDE receive returned non-finite data")
        return ArmReading(q, qd, pose)

    @property
    def target(self) -> np.ndarray | None:
        with self._lock:
            return None if self._target is None else self._target.copy()


# --- pose conversion ------------------------------------------------------------------------------


def axis_angle_to_quaternion(rotvec: Sequence[float]) -> np.ndarray:
    """Rotation vector (UR's rx, ry, rz) to a unit quaternion (x, y, z, w)."""
    r = np.asarray(rotvec, dtype=float)
    angle = float(np.linalg.norm(r))
    if angle < 1e-12:
        return np.array([0.5 * r[0], 0.5 * r[1], 0.5 * r[2], 1.0]) / np.sqrt(
            1.0 + 0.25 * angle * angle
        )
    s = math.sin(0.5 * angle) / angle
    return np.array([r[0] * s, r[1] * s, r[2] * s, math.cos(0.5 * angle)])


def tcp_pose_to_position_quaternion(pose: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    pose = np.asarray(pose, dtype=float)
    return pose[:3].copy(), axis_angle_to_quaternion(pose[3:6])


# --- the real interfaces (hardware only) -------------------------------------------------------


def connect_rtde(robot_ip: str, frequency_hz: float = 500.0) -> tuple[Any, Any]:
    """Open ur_rtde control and receive interfaces to a robot. HARDWARE ONLY.

    Imported lazily so that everything else in hato runs without ur-rtde installed.
    """
    try:
        import rtde_control
        import rtde_receive
    except ImportError as e:
        raise ImportError(
            "the UR5e driver needs the ur-rtde package: pip install '.[hw]'"
        ) from e
    if not robot_ip:
        raise ValueError("robot_ip is empty: set the arm's IP address")
    try:
        control = rtde_control.RTDEControlInterface(robot_ip, frequency_hz)
        receive = rtde_receive.RTDEReceiveInterface(robot_ip, frequency_hz)
    except RuntimeError as e:
        raise RuntimeError(
            f"cannot connect to the UR5e at {robot_ip}: {e} (robot powered, in remote control, "
            "reachable on the network?)"
        ) from e
    return control, receive
