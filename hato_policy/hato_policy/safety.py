"""Checks on policy output before anything reaches an actuator.

A chunk is refused whole when it is not finite, has the wrong shape, or leaves the rig's ranges
(arm joints outside the UR5e limits, hand values outside 0..1 by more than a tolerance). Every
executed action then passes the same guards as teleop: the arm through
:func:`hato_teleop.arm_control.limit_arm_command` (joint limits, speed limit, at most
``max_deviation`` from the measured joints), the hands through
:func:`hato_teleop.hand_mapping.step_limited`. An arm with a Cartesian safety box
(:mod:`hato_teleop.safety_box`, the IK controller's) then has its command's tool position
checked by forward kinematics of the one arm model (``hato.robot.ik.ArmIK``): outside the box,
``clip`` replaces the command by the IK's joints for the tool moved into the box (limited again),
``refuse`` keeps the previous command; either way it is counted. A command that brings a tool
already outside closer to the box is let through, so an arm started outside can come back.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from hato_teleop.arm_control import limit_arm_command
from hato_teleop.hand_mapping import step_limited
from hato_teleop.safety_box import (
    JOINT_TOLERANCE_M,
    SafetyBox,
    joint_command_allowed,
    joint_command_into_box,
)

from hato import rig
from hato.robot.ik import ArmIK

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
    """Limits each executed action against the previous command and the measured joints, and
    keeps each arm's tool inside its safety box (``boxes``: side -> box, absent or None: none)."""

    def __init__(self, limits: Limits, dt: float,
                 boxes: Mapping[str, SafetyBox | None] | None = None):
        limits.validate()
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"control period must be positive, got {dt}")
        self.limits = limits
        self.dt = dt
        self.boxes = {s: b for s, b in (boxes or {}).items() if b is not None}
        for side in self.boxes:
            rig.check_side(side)
        self._ik = {side: ArmIK(side) for side in self.boxes}  # FK and IK of the one model
        self.previous: np.ndarray | None = None  # the last command (24,)
        self.limited = 0  # actions changed by a speed or distance limit
        self.box_clipped = 0  # arm commands brought back into their safety box
        self.box_refused = 0  # arm commands refused by the box (the previous one was kept)
        self.last_box_event = ""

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
            out[sl] = self._limit_arm(a[sl], self.previous[sl], m[sl])
            sh = SLICES[f"{side}_hand"]
            out[sh] = step_limited(self.previous[sh], a[sh], lim.hand_max_rate * self.dt)
        if float(np.abs(out - a).max()) > 1e-9:
            self.limited += 1
        for side, box in self.boxes.items():
            sl = SLICES[f"{side}_arm"]
            out[sl] = self._into_box(side, box, out[sl], self.previous[sl], m[sl])
        self.previous = out
        return out.copy()

    def between(self, q: np.ndarray, last_sent: np.ndarray | None) -> np.ndarray:
        """A command interpolated between two checked ones (the policy node's 50 Hz stream
        between its 10 Hz steps) checked against the boxes again: a joint-space line between two
        tool positions inside a box can bow out of it. An arm whose interpolated tool leaves its
        box keeps ``last_sent`` (counted as refused)."""
        out = np.array(q, dtype=np.float64).reshape(-1)
        for side, box in self.boxes.items():
            sl = SLICES[f"{side}_arm"]
            prev = None if last_sent is None else np.asarray(last_sent, dtype=np.float64)[sl]
            if joint_command_allowed(out[sl], prev, box, self._ik[side].fk):
                continue
            if prev is None:
                assert self.previous is not None
                prev = self.previous[sl]  # the last checked step: inside the box
            self.box_refused += 1
            tool = np.round(self._ik[side].fk(out[sl])[:3, 3], 3).tolist()
            self.last_box_event = (f"{side} arm interpolated tool at {tool} m, outside the "
                                   "safety box: refused, holding the last command sent")
            out[sl] = prev
        return out

    def _limit_arm(self, q: np.ndarray, previous: np.ndarray, measured: np.ndarray) -> np.ndarray:
        lim = self.limits
        return limit_arm_command(q, previous, measured, lim.max_joint_velocity, self.dt,
                                 rig.ARM_LOWER, rig.ARM_UPPER, lim.max_deviation)

    def _into_box(self, side: str, box: SafetyBox, q: np.ndarray, previous: np.ndarray,
                  measured: np.ndarray) -> np.ndarray:
        """The arm command with its tool inside the box: unchanged, clipped or the previous."""
        ik = self._ik[side]
        tool = ik.fk(q)[:3, 3]
        if box.contains(tool, JOINT_TOLERANCE_M):
            return q
        where = f"{side} arm tool at {np.round(tool, 3).tolist()} m, outside the safety box"
        if box.mode == "clip":
            q_in = joint_command_into_box(q, box, ik)
            if q_in is not None:
                q_in = self._limit_arm(q_in, previous, measured)
                if joint_command_allowed(q_in, previous, box, ik.fk):
                    self.box_clipped += 1
                    self.last_box_event = f"{where}: clipped"
                    return q_in
        if joint_command_allowed(q, previous, box, ik.fk):
            return q  # closer to the box than the previous command: the way back in
        self.box_refused += 1
        self.last_box_event = f"{where}: refused, holding the previous command"
        return previous.copy()
