"""Controller pose -> end-effector target, with the teleop clutch.

Frames. The rig's world frame is the authors' common frame (hato_sim.layout): z up, the robot
looks along -y, the left arm on +x; the operator stands behind the arms facing -y, so their left
is +x. The Quest reports each controller in the headset's tracking frame as the oculus_reader
app streams it; the authors' fixed rotation [[1,0,0],[0,0,1],[0,-1,0]] (``quest_rotation``,
Quest -> world) takes its x to the operator's left, its y to down and its z toward the operator
(so moving a controller forward is -z, left +x, up -y in that frame). Each arm base is yawed by
``base_yaw`` (hato.rig.ARM_BASE_YAW) about world z, so a controller motion becomes, in that arm's
base frame, ``R_base_quest = Rz(base_yaw)^T @ quest_rotation``.

Clutch ("pause and adjust"). While the trigger is released the arm holds; on the rising edge
the controller's pose and the arm's current end-effector pose are stored as references and the
target is that EEF pose (no motion); while held the target is the reference EEF pose moved by the
controller's motion since the reference (translation scaled, rotation applied about the same axes
the controller turned about). Releasing and re-engaging starts from wherever the arm is, so the
arm never jumps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hato import rig

# The authors' Quest -> common-frame rotation (the common frame is this rig's world frame).
AUTHORS_QUEST_TO_UR = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
DEFAULT_QUEST_ROTATION = AUTHORS_QUEST_TO_UR
# Directions of the operator's hand in the Quest frame that this rotation implies.
QUEST_FORWARD = np.array([0.0, 0.0, -1.0])
QUEST_LEFT = np.array([1.0, 0.0, 0.0])
QUEST_UP = np.array([0.0, -1.0, 0.0])
ENGAGE_THRESHOLD = 0.5
DEFAULT_TRANSLATION_SCALE = 2.0


_EYE3 = np.eye(3)


def rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def check_rotation(r: np.ndarray, what: str = "rotation") -> np.ndarray:
    """A 3x3 proper rotation or a ValueError naming the problem (cheap: runs on every sample)."""
    r = np.asarray(r, dtype=float)
    if r.shape == (9,):
        r = r.reshape(3, 3)
    if r.shape != (3, 3):
        raise ValueError(f"{what} must be 3x3 (or 9 values row-major), got shape {r.shape}")
    a, b, c, d, e, f, g, h, i = r.ravel().tolist()
    if not math.isfinite(a + b + c + d + e + f + g + h + i):
        raise ValueError(f"{what} has non-finite values")
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if float(np.abs(r @ r.T - _EYE3).max()) > 1e-6 or det < 0:
        raise ValueError(f"{what} is not a proper rotation matrix: {r.tolist()}")
    return r


def check_pose(t: np.ndarray, what: str = "pose") -> np.ndarray:
    """A finite 4x4 rigid transform or a ValueError naming the problem."""
    t = np.asarray(t, dtype=float)
    if t.shape != (4, 4):
        raise ValueError(f"{what} must be 4x4, got shape {t.shape}")
    if not math.isfinite(float(t.sum())):
        raise ValueError(f"{what} has non-finite values")
    check_rotation(t[:3, :3], f"{what} rotation")
    return t


def quest_to_base_rotation(side: str, quest_rotation: np.ndarray | None = None,
                           base_yaw: float | None = None) -> np.ndarray:
    """R_base_quest for one arm."""
    q = DEFAULT_QUEST_ROTATION if quest_rotation is None else check_rotation(quest_rotation)
    yaw = rig.ARM_BASE_YAW[rig.check_side(side)] if base_yaw is None else float(base_yaw)
    return rot_z(yaw).T @ q


@dataclass
class ClutchEvent:
    engaged: bool
    rising: bool
    falling: bool


class ClutchMapper:
    """The clutch and the controller-to-EEF mapping for one arm (pure; no I/O)."""

    def __init__(self, side: str, translation_scale: float = DEFAULT_TRANSLATION_SCALE,
                 quest_rotation: np.ndarray | None = None, base_yaw: float | None = None,
                 engage_threshold: float = ENGAGE_THRESHOLD, rotation_enabled: bool = True):
        if not math.isfinite(translation_scale) or translation_scale <= 0:
            raise ValueError(f"translation_scale must be a positive number, got {translation_scale}")
        if not 0.0 < engage_threshold < 1.0:
            raise ValueError(f"engage_threshold must be in (0, 1), got {engage_threshold}")
        self.side = rig.check_side(side)
        self.scale = float(translation_scale)
        self.r_bq = quest_to_base_rotation(side, quest_rotation, base_yaw)
        self.threshold = engage_threshold
        self.rotation_enabled = rotation_enabled
        self.engaged = False
        self.ref_ctrl: np.ndarray | None = None
        self.ref_eef: np.ndarray | None = None
        self.target: np.ndarray | None = None

    def update(self, controller_pose: np.ndarray, trigger: float,
               current_eef: np.ndarray) -> tuple[np.ndarray | None, ClutchEvent]:
        """New controller sample -> (target EEF pose in the base frame or None to hold, event).

        ``current_eef`` is the arm's present tool pose (base frame), used as the reference on
        engagement. Returns None while released: the caller holds the last command.
        """
        if not math.isfinite(trigger):
            raise ValueError(f"trigger is not finite: {trigger}")
        controller_pose = check_pose(controller_pose, "controller pose")
        on = trigger > self.threshold
        rising = on and not self.engaged
        falling = self.engaged and not on
        self.engaged = on
        ev = ClutchEvent(on, rising, falling)
        if not on:
            self.target = None
            return None, ev
        if rising:
            self.ref_ctrl = controller_pose.copy()
            self.ref_eef = check_pose(current_eef, "current EEF pose").copy()
            self.target = self.ref_eef.copy()
            return self.target.copy(), ev
        self.target = self.map(controller_pose)
        return self.target.copy(), ev

    def map(self, controller_pose: np.ndarray) -> np.ndarray:
        """Target = reference EEF moved by the controller motion since the reference."""
        assert self.ref_ctrl is not None and self.ref_eef is not None
        dp_q = controller_pose[:3, 3] - self.ref_ctrl[:3, 3]
        out = self.ref_eef.copy()
        out[:3, 3] = self.ref_eef[:3, 3] + self.scale * (self.r_bq @ dp_q)
        if self.rotation_enabled:
            dr_q = controller_pose[:3, :3] @ self.ref_ctrl[:3, :3].T  # spatial, Quest frame
            dr_b = self.r_bq @ dr_q @ self.r_bq.T
            out[:3, :3] = dr_b @ self.ref_eef[:3, :3]
        return out

    def controller_for_target(self, target_eef: np.ndarray) -> np.ndarray:
        """The controller pose that maps to ``target_eef`` (inverse map; the scripted operator
        uses it to decide where to move its hand)."""
        assert self.ref_ctrl is not None and self.ref_eef is not None
        out = self.ref_ctrl.copy()
        dp_b = target_eef[:3, 3] - self.ref_eef[:3, 3]
        out[:3, 3] = self.ref_ctrl[:3, 3] + self.r_bq.T @ dp_b / self.scale
        if self.rotation_enabled:
            dr_b = target_eef[:3, :3] @ self.ref_eef[:3, :3].T
            dr_q = self.r_bq.T @ dr_b @ self.r_bq
            out[:3, :3] = dr_q @ self.ref_ctrl[:3, :3]
        return out


def pose_error(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(position error m, rotation error rad) between two 4x4 poses."""
    dp = float(np.linalg.norm(a[:3, 3] - b[:3, 3]))
    r = a[:3, :3].T @ b[:3, :3]
    c = (np.trace(r) - 1.0) / 2.0
    return dp, float(math.acos(min(1.0, max(-1.0, c))))
