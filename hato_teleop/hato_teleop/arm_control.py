"""One arm's teleop control step: clutch mapping, then IK / delta / EEF target, then safety limits.

This is the ROS-agnostic core of the arm_ik_controller node. Every joint command it returns has
been checked: finite, inside the joint limits, at most ``max_joint_velocity * dt`` from the
previous command and at most ``max_deviation`` from the measured joints (the authors' +-0.5 rad
guard), and, when the arm has a safety box (:mod:`hato_teleop.safety_box`), its EEF target is
clipped into the box or refused and its tool position stays in the box. A failed IK solve, a
rejected input or a refused target keeps the last command and is counted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hato import rig
from hato_teleop.ik import ArmIK, limit_command
from hato_teleop.mapping import DEFAULT_TRANSLATION_SCALE, ClutchMapper, check_pose
from hato_teleop.safety_box import SafetyBox, apply_safety_box, joint_command_allowed

MODES = ("ik", "delta", "eef")


def limit_arm_command(q_new: np.ndarray, q_prev: np.ndarray, q_meas: np.ndarray,
                      max_velocity: np.ndarray | float, dt: float, lower: np.ndarray,
                      upper: np.ndarray, max_deviation: float) -> np.ndarray:
    """The arm guard every joint command passes (teleop and policy alike): joint limits, at most
    ``max_velocity * dt`` from the previous command, at most ``max_deviation`` from the measured
    joints (never command further than that from where the arm actually is)."""
    q = limit_command(q_new, q_prev, max_velocity, dt, lower, upper)
    return np.minimum(np.maximum(q, q_meas - max_deviation), q_meas + max_deviation)


@dataclass
class ArmStepResult:
    """What one control step decided."""

    q_command: np.ndarray | None  # joint targets to publish (None in eef mode)
    eef_target: np.ndarray | None  # 4x4 target (base frame) when engaged, else None
    engaged: bool
    moved: bool  # False when holding (released, failure, rejected input)


@dataclass
class ArmCounters:
    steps: int = 0
    ik_failures: int = 0
    rejected_inputs: int = 0
    velocity_limited: int = 0
    engagements: int = 0
    resyncs: int = 0
    box_clipped: int = 0  # EEF targets moved into the safety box
    box_refused: int = 0  # targets or joint commands refused by the safety box
    last_error: str = ""
    extra: dict = field(default_factory=dict)


class ArmTeleop:
    """Clutch + IK for one arm. Call :meth:`step` once per control period."""

    def __init__(self, side: str, mode: str = "ik",
                 translation_scale: float = DEFAULT_TRANSLATION_SCALE,
                 quest_rotation: np.ndarray | None = None, base_yaw: float | None = None,
                 max_joint_velocity: float | np.ndarray = 1.5, max_deviation: float = 0.5,
                 rate_hz: float = 100.0, delta_gain: float = 1.0,
                 ik: ArmIK | None = None, rotation_enabled: bool = True,
                 resync_threshold: float = 0.3, safety_box: SafetyBox | None = None):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        vmax = np.broadcast_to(np.asarray(max_joint_velocity, dtype=float), (rig.ARM_DOF,)).copy()
        if not np.all(np.isfinite(vmax)) or np.any(vmax <= 0):
            raise ValueError(f"max_joint_velocity must be positive, got {max_joint_velocity}")
        if np.any(vmax > rig.ARM_MAX_VELOCITY):
            raise ValueError(f"max_joint_velocity {vmax.tolist()} exceeds the UR5e rating "
                             f"{rig.ARM_MAX_VELOCITY.tolist()} rad/s")
        if not (math.isfinite(max_deviation) and max_deviation > 0):
            raise ValueError(f"max_deviation must be positive, got {max_deviation}")
        self.side = rig.check_side(side)
        self.mode = mode
        self.dt = 1.0 / rate_hz
        self.vmax = vmax
        self.max_deviation = float(max_deviation)
        self.delta_gain = float(delta_gain)
        # Released and the arm is this far (rad) from the held command: something else moved
        # it (a sim reset, a hand guide): hold where it is instead of dragging it back.
        self.resync_threshold = float(resync_threshold)
        self.ik = ik or ArmIK(side)
        self.clutch = ClutchMapper(side, translation_scale, quest_rotation, base_yaw,
                                   rotation_enabled=rotation_enabled)
        self.q_cmd: np.ndarray | None = None  # the last command sent
        self.safety_box = safety_box
        self.counters = ArmCounters()

    @property
    def lower(self) -> np.ndarray:
        return self.ik.lower

    @property
    def upper(self) -> np.ndarray:
        return self.ik.upper

    def reset(self, q_measured: np.ndarray) -> None:
        """Forget the last command (the arm was moved by something else, e.g. a sim reset)."""
        self.q_cmd = np.clip(np.asarray(q_measured, dtype=float), self.lower, self.upper)
        self.clutch.engaged = False

    def _reject(self, why: str) -> None:
        self.counters.rejected_inputs += 1
        self.counters.last_error = why

    def step(self, controller_pose: np.ndarray | None, trigger: float,
             q_measured: np.ndarray) -> ArmStepResult:
        """One control period. ``controller_pose`` None = no controller sample yet (hold)."""
        self.counters.steps += 1
        q_meas = np.asarray(q_measured, dtype=float).reshape(-1)
        if q_meas.shape != (rig.ARM_DOF,) or not math.isfinite(float(q_meas.sum())):
            # Without a trustworthy measurement no new command is computed.
            self._reject(f"measured joints invalid: {q_meas.tolist()}")
            return ArmStepResult(None if self.q_cmd is None else self.q_cmd.copy(), None,
                                 self.clutch.engaged, False)
        if self.q_cmd is None:
            self.reset(q_meas)
        assert self.q_cmd is not None
        hold = ArmStepResult(None if self.mode == "eef" else self.q_cmd.copy(), None,
                             self.clutch.engaged, False)
        if controller_pose is None:
            return hold
        try:
            # The reference EEF is where the last command puts the flange: engaging never jumps.
            target, ev = self.clutch.update(controller_pose, float(trigger),
                                            self.ik.fk(self.q_cmd))
        except ValueError as e:
            self._reject(str(e))
            hold.engaged = self.clutch.engaged
            return hold
        if ev.rising:
            self.counters.engagements += 1
        if target is None:
            if float(np.abs(q_meas - self.q_cmd).max()) > self.resync_threshold:
                self.counters.resyncs += 1
                self.reset(q_meas)
            return ArmStepResult(None if self.mode == "eef" else self.q_cmd.copy(), None,
                                 False, False)
        try:
            check_pose(target, "EEF target")
        except ValueError as e:
            self._reject(str(e))
            return hold
        box = apply_safety_box(target, self.safety_box)
        if box.refused:
            self.counters.box_refused += 1
            self.counters.last_error = "EEF target outside the safety box: refused"
            return hold
        if box.clipped:
            self.counters.box_clipped += 1
        target = box.target
        if self.mode == "eef":
            return ArmStepResult(None, target, True, True)
        if ev.rising:
            return ArmStepResult(self.q_cmd.copy(), target, True, False)
        if self.mode == "ik":
            res = self.ik.solve(target, self.q_cmd)
            if not res.success:
                self.counters.ik_failures += 1
                self.counters.last_error = (f"IK failed ({res.reason}): pos err "
                                            f"{res.pos_err:.4f} m, rot err {res.rot_err:.4f} rad")
                return ArmStepResult(self.q_cmd.copy(), target, True, False)
            q_new = res.q
        else:  # delta: one first-order step from the last command
            q_new = self.ik.delta(target, self.q_cmd, self.delta_gain)
        return ArmStepResult(self._limit(q_new, q_meas), target, True, True)

    def _limit(self, q_new: np.ndarray, q_meas: np.ndarray) -> np.ndarray:
        assert self.q_cmd is not None
        if not math.isfinite(float(q_new.sum())):
            self._reject("solver produced non-finite joints")
            return self.q_cmd.copy()
        q = limit_arm_command(q_new, self.q_cmd, q_meas, self.vmax, self.dt, self.lower,
                              self.upper, self.max_deviation)
        if float(np.abs(q - q_new).max()) > 1e-9:
            self.counters.velocity_limited += 1
        if not joint_command_allowed(q, self.q_cmd, self.safety_box, self.ik.fk):
            self.counters.box_refused += 1
            self.counters.last_error = "joint command would put the tool outside the safety box"
            return self.q_cmd.copy()
        self.q_cmd = q
        return q.copy()
