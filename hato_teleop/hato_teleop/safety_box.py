"""An optional Cartesian safety box per arm: bounds on the tool (flange) position in the arm's
base frame, e.g. never below the table top, never into the other arm's half.

ROS-agnostic: the IK controller applies it to every EEF target and to every joint command it is
about to publish, and any other node that sends arm commands (a policy node) calls the same
functions before a command leaves it. The flange is hato's EEF everywhere (``eef_pose``, IK
targets); choose the bounds with the hand's length below the flange in mind.

Two ways to treat a target outside the box (``mode``):

* ``"clip"``: a pose target is moved to the nearest point of the box (its orientation is kept);
* ``"refuse"``: the target is dropped and the caller holds its last command.

A joint command (whose tool position comes from forward kinematics) cannot be clipped in
Cartesian space directly: :func:`joint_command_allowed` refuses one that would put the tool outside
the box, unless it brings a tool that is already outside closer to the box (so an arm started
outside can always be brought back in). A source of joint targets (the policy node) that clips
asks the one IK for joints near its target with the tool moved into the box
(:func:`joint_command_into_box`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

BOX_MODES = ("clip", "refuse")
# Slack for joint commands: forward kinematics of a command clipped onto a face lands within
# numerical noise of it.
JOINT_TOLERANCE_M = 1e-6


class ArmKinematics(Protocol):
    """What the box needs of an arm's kinematics (``hato.robot.ik.ArmIK``)."""

    pos_tol: float

    def fk(self, q: np.ndarray) -> np.ndarray: ...

    def solve(self, target: np.ndarray, q_seed: np.ndarray) -> Any: ...


@dataclass(frozen=True)
class SafetyBox:
    """Axis-aligned bounds (metres) of the tool position in one arm's base frame."""

    lower: np.ndarray  # x, y, z minimum
    upper: np.ndarray  # x, y, z maximum
    mode: str = "clip"

    def __post_init__(self) -> None:
        lo = np.asarray(self.lower, dtype=float).reshape(-1)
        hi = np.asarray(self.upper, dtype=float).reshape(-1)
        if lo.shape != (3,) or hi.shape != (3,):
            raise ValueError(f"safety box bounds need 3 values each, got {lo.size} and {hi.size}")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError(f"safety box bounds must be finite, got {lo.tolist()}, {hi.tolist()}")
        if np.any(lo >= hi):
            raise ValueError(f"safety box needs lower < upper on every axis, got lower "
                             f"{lo.tolist()}, upper {hi.tolist()}")
        if self.mode not in BOX_MODES:
            raise ValueError(f"safety box mode must be one of {BOX_MODES}, got {self.mode!r}")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @classmethod
    def from_parameter(cls, values: Sequence[float], mode: str = "clip") -> SafetyBox | None:
        """From a parameter ``[x_min, y_min, z_min, x_max, y_max, z_max]``; empty means no box."""
        v = [float(x) for x in values]
        if not v:
            return None
        if len(v) != 6:
            raise ValueError("safety_box needs 6 values [x_min, y_min, z_min, x_max, y_max, "
                             f"z_max] (m, base frame) or none, got {len(v)}")
        return cls(np.array(v[:3]), np.array(v[3:]), mode)

    def contains(self, position: np.ndarray, tolerance: float = 0.0) -> bool:
        p = np.asarray(position, dtype=float)
        return bool(np.all(p >= self.lower - tolerance) and np.all(p <= self.upper + tolerance))

    def distance(self, position: np.ndarray) -> float:
        """How far (m) a position lies outside the box (0 inside)."""
        p = np.asarray(position, dtype=float)
        return float(np.linalg.norm(p - np.clip(p, self.lower, self.upper)))


@dataclass
class BoxDecision:
    """What :func:`apply_safety_box` did with one target."""

    target: np.ndarray | None  # the pose to use (clipped or unchanged), None when refused
    outside: bool  # the requested target was outside the box
    clipped: bool
    refused: bool


def apply_safety_box(target: np.ndarray, box: SafetyBox | None) -> BoxDecision:
    """Check a 4x4 tool pose target (base frame) against an arm's safety box before it is used.

    Inside (or no box): the target unchanged. Outside: with ``box.mode == "clip"`` the same
    orientation at the nearest position inside the box; with ``"refuse"`` no target (``None``):
    the caller keeps its last command. A non-finite target raises ValueError.
    """
    t = np.asarray(target, dtype=float)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise ValueError(f"tool target must be a finite 4x4 pose, got shape {t.shape}")
    if box is None or box.contains(t[:3, 3]):
        return BoxDecision(t, False, False, False)
    if box.mode == "refuse":
        return BoxDecision(None, True, False, True)
    out = t.copy()
    out[:3, 3] = np.clip(t[:3, 3], box.lower, box.upper)
    return BoxDecision(out, True, True, False)


def joint_command_allowed(q_command: np.ndarray, q_previous: np.ndarray | None,
                          box: SafetyBox | None, fk: Callable[[np.ndarray], np.ndarray]) -> bool:
    """Whether a joint command may be sent: its tool position (``fk(q)[:3, 3]``) is inside the
    box, or no further outside than the previous command's (recovering from outside is allowed).
    ``fk`` is the arm's forward kinematics to the flange, e.g. ``hato_teleop.ik.ArmIK(side).fk``.
    """
    if box is None:
        return True
    p = fk(np.asarray(q_command, dtype=float))[:3, 3]
    if box.contains(p, JOINT_TOLERANCE_M):
        return True
    if q_previous is None:
        return False
    before = box.distance(fk(np.asarray(q_previous, dtype=float))[:3, 3])
    return box.distance(p) < before + JOINT_TOLERANCE_M


def joint_command_into_box(q_command: np.ndarray, box: SafetyBox,
                           ik: ArmKinematics) -> np.ndarray | None:
    """Joints near ``q_command`` that put the tool inside ``box``: the IK, seeded with the
    command, toward the command's own tool pose with its position clipped into the box (the
    orientation kept). The clipped position lies the IK's position tolerance inside the faces, so
    a converged solution cannot land outside. None when the IK does not converge."""
    q = np.asarray(q_command, dtype=float)
    pose = ik.fk(q)
    margin = np.minimum(ik.pos_tol, 0.25 * (box.upper - box.lower))
    pose[:3, 3] = np.clip(pose[:3, 3], box.lower + margin, box.upper - margin)
    res = ik.solve(pose, q)
    if not res.success or not box.contains(ik.fk(res.q)[:3, 3], JOINT_TOLERANCE_M):
        return None
    return np.asarray(res.q, dtype=float)
