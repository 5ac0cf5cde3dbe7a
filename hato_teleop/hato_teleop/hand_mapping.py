"""Controller grip and thumbstick -> Ability Hand joint targets.

The grip drives the four non-thumb fingers together (a power grasp proportional to the press);
the thumbstick drives the thumb's flexor (stick y) and rotator (stick x). Two thumb mappings, as
the authors used: ``absolute`` (stick position -> joint position, centred stick = mid range) and
``relative`` (the stick integrates a reference: ref = clip(ref + gain * stick, 0, 1), from 0.5),
which lets the operator let go of the stick and keep the thumb where it is.

Commands in 0..1 become degrees with the authors' floor: deg = floor + cmd * (upper - floor),
upper = [grip_range] * 4 + [90, 120]. Published positions are radians of those degrees, thumb
rotator positive (the hardware sign is the driver's business).
"""

from __future__ import annotations

import math

import numpy as np

from hato import rig

MAPPINGS = ("absolute", "relative")
DEFAULT_GRIP_RANGE = 110.0
RELATIVE_GAIN = 0.1


def upper_deg(grip_range: float = DEFAULT_GRIP_RANGE) -> np.ndarray:
    return np.array([grip_range] * 4 + [rig.HAND_UPPER_DEG[4], rig.HAND_UPPER_DEG[5]])


def step_limited(previous: np.ndarray, target: np.ndarray, max_step: float) -> np.ndarray:
    """A normalised hand command moved from ``previous`` toward ``target`` by at most
    ``max_step`` per joint (the authors' +-0.1 per tick guard), kept in 0..1."""
    prev = np.asarray(previous, dtype=float)
    return np.clip(prev + np.clip(np.asarray(target, dtype=float) - prev, -max_step, max_step),
                   0.0, 1.0)


class HandMapper:
    """Stateful (relative mode integrates) mapping for one hand."""

    def __init__(self, mapping: str = "relative", grip_range: float = DEFAULT_GRIP_RANGE,
                 floor_deg: float = rig.HAND_COMMAND_FLOOR_DEG, gain: float = RELATIVE_GAIN,
                 deadzone: float = 0.05):
        if mapping not in MAPPINGS:
            raise ValueError(f"mapping must be one of {MAPPINGS}, got {mapping!r}")
        if not (math.isfinite(grip_range) and floor_deg < grip_range <= rig.HAND_UPPER_DEG[0]):
            raise ValueError(
                f"grip_range must be in ({floor_deg}, {rig.HAND_UPPER_DEG[0]}] degrees, "
                f"got {grip_range}")
        self.mapping = mapping
        self.upper = upper_deg(grip_range)
        self.floor = float(floor_deg)
        self.gain = float(gain)
        self.deadzone = float(deadzone)
        self.thumb_ref = np.array([0.5, 0.5])  # (flexor, rotator) in 0..1

    def reset(self) -> None:
        self.thumb_ref = np.array([0.5, 0.5])

    def command(self, grip: float, stick: tuple[float, float] | np.ndarray) -> np.ndarray:
        """Normalised 0..1 command (6, hato.rig order) for one controller sample."""
        stick = np.asarray(stick, dtype=float)
        if stick.shape != (2,):
            raise ValueError(f"thumbstick must have 2 values, got shape {stick.shape}")
        if not (math.isfinite(grip) and np.all(np.isfinite(stick))):
            raise ValueError(f"non-finite hand input: grip={grip}, stick={stick.tolist()}")
        g = min(max(float(grip), 0.0), 1.0)
        stick = np.clip(stick, -1.0, 1.0)
        # stick y (up) flexes the thumb, stick x (right) turns the rotator.
        s = np.array([stick[1], stick[0]])
        if self.mapping == "absolute":
            thumb = np.clip(0.5 + 0.5 * s, 0.0, 1.0)
        else:
            s = np.where(np.abs(s) < self.deadzone, 0.0, s)
            self.thumb_ref = np.clip(self.thumb_ref + self.gain * s, 0.0, 1.0)
            thumb = self.thumb_ref.copy()
        return np.concatenate([[g] * 4, thumb])

    def to_degrees(self, cmd: np.ndarray) -> np.ndarray:
        cmd = np.clip(np.asarray(cmd, dtype=float), 0.0, 1.0)
        return self.floor + cmd * (self.upper - self.floor)

    def joint_targets(self, grip: float, stick: tuple[float, float] | np.ndarray) -> np.ndarray:
        """Radians of the hardware degrees, hato.rig order, rotator positive."""
        return np.deg2rad(self.to_degrees(self.command(grip, stick)))

    def norm_for_degrees(self, deg: np.ndarray) -> np.ndarray:
        """Inverse of to_degrees (the scripted operator uses it to aim the thumb)."""
        return np.clip((np.asarray(deg, dtype=float) - self.floor) / (self.upper - self.floor),
                       0.0, 1.0)
