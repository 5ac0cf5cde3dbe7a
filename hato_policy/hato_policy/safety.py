"""Checks on policy output before anything reaches an actuator.

A chunk is refused whole when it is not finite, has the wrong shape, or leaves the rig's ranges
(arm joints outside the UR5e limits, hand values outside 0..1 by more than a tolerance). Every
executed action then passes the same guards as teleop: the arm through
:func:`hato_teleop.arm_control.limit_arm_command` (joint limits, speed limit, at most
``max_deviation`` from the measured joints), the hands through
:func:`hato_teleop.hand_mapping.step_limited`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from hato_teleop.arm_control import limit_arm_command
from hato_teleop.hand_mapping import step_limited

from hato import rig

SLICES = rig.action_slices()


@dataclass(frozen=True)
class Limits:
    max_joint_velocity: float = 1.5  # rad/s, the arm_ik_controller's default
    max_deviation: float = 0.5  # rad from the measured joints (the authors' guard)
    hand_max_rate: float = 3.0  # normalised units/s: the hand controller's 0.1 per tick at 30 Hz
    hand_tolerance: float = 0.05  # hand values this far outside 0..1 are clipped, beyond: refused

    def validate(self) -> None:
        for name in ("max_joint_velocity", "max_deviation", "hand_max_rate"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be positive, got {v}")
        if self.max_joint_velocity > float(rig.ARM_MAX_VELOCITY.min()):
            raise ValueError(f"max_joint_velocity {self.max_joint_velocity} exceeds the UR5e "
                             f"rating {float(rig.ARM_MAX_VELOCITY.min())} rad/s")
        if not (math.isfinite(self.hand_tolerance) and 0 <= self.hand_tolerance < 0.5):
            raise ValueError(f"hand_tolerance must be in [0, 0.5), got {self.hand_tolerance}")


def check_chunk(actions: np.ndarray, limits: Limits | None = None) -> np.ndarray:
    """The chunk as float64 (horizon, 24) with hand values clipped to 0..1, or ValueError saying
    what is wrong with it."""
    limits = limits or Limits()
    a = np.asarray(actions, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != rig.ACTION_DIM or a.shape[0] < 1:
        raise ValueError(f"chunk has shape {a.shape}, expected (horizon, {rig.ACTION_DIM})")
    bad = ~np.isfinite(a)
    if bad.any():
        rows, cols = np.nonzero(bad)
        raise ValueError(f"chunk has {int(bad.sum())} non-finite values (first at row "
                         f"{rows[0]}, dimension {cols[0]})")
    for side in rig.SIDES:
        arm = a[:, SLICES[f"{side}_arm"]]
        if np.any(arm < rig.ARM_LOWER) or np.any(arm > rig.ARM_UPPER):
            raise ValueError(f"chunk has {side} arm joints outside the UR5e limits "
                             f"(range {arm.min():.3f} .. {arm.max():.3f} rad)")
        hand = a[:, SLICES[f"{side}_hand"]]
        tol = limits.hand_tolerance
        if np.any(hand < -tol) or np.any(hand > 1.0 + tol):
            raise ValueError(f"chunk has {side} hand values outside 0..1 "
                             f"(range {hand.min():.3f} .. {hand.max():.3f})")
        a[:, SLICES[f"{side}_hand"]] = np.clip(hand, 0.0, 1.0)
    return a


class ActionGuard:
    """Limits each executed action against the previous command and the measured joints."""

    def __init__(self, limits: Limits, dt: float):
        limits.validate()
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"control period must be positive, got {dt}")
        self.limits = limits
        self.dt = dt
        self.previous: np.ndarray | None = None  # the last command (24,)
        self.limited = 0  # actions changed by a limit

    def hold(self, measured: np.ndarray) -> np.ndarray:
        """A command that holds the measured state (24-D, arms rad, hands 0..1); it becomes the
        reference the next action is limited against."""
        m = np.asarray(measured, dtype=np.float64).reshape(-1)
        if m.shape != (rig.ACTION_DIM,) or not np.all(np.isfinite(m)):
            raise ValueError(f"measured state must be {rig.ACTION_DIM} finite values")
        cmd = m.copy()
        for side in rig.SIDES:
            sl = SLICES[f"{side}_arm"]
            cmd[sl] = np.clip(cmd[sl], rig.ARM_LOWER, rig.ARM_UPPER)
            cmd[SLICES[f"{side}_hand"]] = np.clip(cmd[SLICES[f"{side}_hand"]], 0.0, 1.0)
        self.previous = cmd
        return cmd.copy()

    def limit(self, action: np.ndarray, measured: np.ndarray) -> np.ndarray:
        """The command to send for ``action`` given the measured state (both 24-D)."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        m = np.asarray(measured, dtype=np.float64).reshape(-1)
        if a.shape != (rig.ACTION_DIM,) or not np.all(np.isfinite(a)):
            raise ValueError(f"action must be {rig.ACTION_DIM} finite values")
        if self.previous is None:
            self.hold(m)
        assert self.previous is not None
        lim = self.limits
        out = np.empty_like(a)
        for side in rig.SIDES:
            sl = SLICES[f"{side}_arm"]
            out[sl] = limit_arm_command(a[sl], self.previous[sl], m[sl], lim.max_joint_velocity,
                                        self.dt, rig.ARM_LOWER, rig.ARM_UPPER, lim.max_deviation)
            sh = SLICES[f"{side}_hand"]
            out[sh] = step_limited(self.previous[sh], a[sh], lim.hand_max_rate * self.dt)
        if float(np.abs(out - a).max()) > 1e-9:
            self.limited += 1
        self.previous = out
        return out.copy()
