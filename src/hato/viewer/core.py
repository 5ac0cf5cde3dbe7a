"""Conversions behind the live view, free of middleware and of rerun.

Everything here takes decoded message fields (numpy arrays, lists, plain numbers) and returns
arrays ready to draw: touch readings laid out as the sensors sit on the fingers, joint series
keyed by the rig's joint names, a policy's action chunk as future flange positions.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hato import rig

# Touch colour scale: idle readings (about 200-400) stay dark, a firm contact (1000) is clearly
# lit, twice that saturates.
TOUCH_VIEW_MIN = float(rig.TOUCH_IDLE_RANGE[0])
TOUCH_VIEW_MAX = 2.0 * rig.TOUCH_CONTACT_THRESHOLD
# Sensors sit on each finger pad in 3 rows (towards the tip) x 2 columns, finger-major, row-major
# (hato.robot.ability_hand TOUCH_ROWS x TOUCH_COLS).
TOUCH_ROWS, TOUCH_COLS = 3, 2
assert TOUCH_ROWS * TOUCH_COLS == rig.TOUCH_PER_FINGER
CELL_PX = 16  # heatmap pixels per sensor
GAP_PX = 6  # pixels between fingers
GAP_VALUE = -1.0  # marks a gap pixel in the normalised heatmap


def touch_finger_order(side: str) -> tuple[str, ...]:
    """Fingers from left to right as the hands lie palm-down in front of the operator, seen from
    above: the left hand's thumb on its right, the right hand's thumb on its left."""
    rig.check_side(side)
    left_to_right = ("pinky", "ring", "middle", "index", "thumb")
    return left_to_right if side == "left" else tuple(reversed(left_to_right))


def touch_grid(values: Sequence[float], side: str,
               sensors_per_finger: int = rig.TOUCH_PER_FINGER) -> np.ndarray:
    """(3, 5, 2) raw readings: [row from the tip, finger left to right, column left to right].

    ``values`` is a TouchArray's finger-major vector in rig.FINGERS order.
    """
    v = np.asarray(values, dtype=float).reshape(-1)
    if sensors_per_finger != rig.TOUCH_PER_FINGER:
        raise ValueError(f"touch: {sensors_per_finger} sensors per finger, the layout has "
                         f"{rig.TOUCH_PER_FINGER}")
    if v.size != rig.TOUCH_PER_HAND:
        raise ValueError(f"touch: {v.size} values, expected {rig.TOUCH_PER_HAND}")
    per_finger = v.reshape(len(rig.FINGERS), TOUCH_ROWS, TOUCH_COLS)  # row 0 nearest the palm
    order = [rig.FINGERS.index(f) for f in touch_finger_order(side)]
    grid = per_finger[order][:, ::-1, :]  # tip row first (drawn at the top)
    if side == "left":  # mirror image of the right hand: columns swap too
        grid = grid[:, :, ::-1]
    return np.transpose(grid, (1, 0, 2)).copy()


def normalise_touch(raw: np.ndarray) -> np.ndarray:
    """Readings to 0..1 on the view's colour scale (NaN counts as no contact)."""
    out = (np.nan_to_num(np.asarray(raw, dtype=float), nan=TOUCH_VIEW_MIN) - TOUCH_VIEW_MIN)
    return np.clip(out / (TOUCH_VIEW_MAX - TOUCH_VIEW_MIN), 0.0, 1.0)


def touch_heatmap(values: Sequence[float], side: str,
                  sensors_per_finger: int = rig.TOUCH_PER_FINGER) -> np.ndarray:
    """Normalised heatmap image (H, W), CELL_PX pixels per sensor, GAP_VALUE between fingers."""
    grid = normalise_touch(touch_grid(values, side, sensors_per_finger))
    n_fingers = grid.shape[1]
    width = n_fingers * TOUCH_COLS * CELL_PX + (n_fingers - 1) * GAP_PX
    img = np.full((TOUCH_ROWS * CELL_PX, width), GAP_VALUE)
    for f in range(n_fingers):
        x0 = f * (TOUCH_COLS * CELL_PX + GAP_PX)
        block = np.kron(grid[:, f, :], np.ones((CELL_PX, CELL_PX)))
        img[:, x0:x0 + TOUCH_COLS * CELL_PX] = block
    return img


@functools.cache
def _inferno_lut() -> np.ndarray:
    from matplotlib import colormaps

    return (colormaps["inferno"](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)


def colorize(heatmap: np.ndarray, gap_rgb: tuple[int, int, int] = (40, 40, 40)) -> np.ndarray:
    """A normalised heatmap (touch_heatmap) as an RGB image; gaps in a neutral grey."""
    idx = np.clip(np.round(heatmap * 255), 0, 255).astype(np.uint8)
    rgb = _inferno_lut()[idx]
    rgb[heatmap == GAP_VALUE] = gap_rgb
    return rgb


def touch_sums(values: Sequence[float]) -> dict[str, float]:
    """Sum of each finger's six readings and of the whole hand (raw units)."""
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size != rig.TOUCH_PER_HAND:
        raise ValueError(f"touch: {v.size} values, expected {rig.TOUCH_PER_HAND}")
    per = v.reshape(len(rig.FINGERS), rig.TOUCH_PER_FINGER).sum(axis=1)
    out = {f: float(s) for f, s in zip(rig.FINGERS, per, strict=True)}
    out["hand"] = float(per.sum())
    return out


def joint_series(names: Sequence[str], positions: Sequence[float],
                 expected: Sequence[str]) -> dict[str, float]:
    """The positions of the ``expected`` joints that a JointState carries, keyed by the rig's
    short joint name (``left_shoulder_pan_joint`` -> ``shoulder_pan``).

    A message without names is taken in the rig's order when its length matches. Joints missing
    from the message or not finite are left out (drawn as a gap), never guessed.
    """
    pos = np.asarray(positions, dtype=float).reshape(-1)
    names = list(names)
    if not names:
        if pos.size != len(expected):
            raise ValueError(f"JointState without names has {pos.size} positions, "
                             f"expected {len(expected)}")
        names = list(expected)
    if len(names) > pos.size:
        raise ValueError(f"JointState has {len(names)} names but {pos.size} positions")
    index = {n: i for i, n in enumerate(names)}
    out: dict[str, float] = {}
    for full in expected:
        i = index.get(full)
        if i is not None and math.isfinite(pos[i]):
            out[short_joint_name(full)] = float(pos[i])
    return out


def short_joint_name(full: str) -> str:
    """``left_shoulder_pan_joint`` -> ``shoulder_pan``; ``right_hand_index`` -> ``index``."""
    for side in rig.SIDES:
        for prefix in (f"{side}_hand_", f"{side}_"):
            if full.startswith(prefix):
                name = full[len(prefix):]
                return name[: -len("_joint")] if name.endswith("_joint") else name
    return full


@dataclass(frozen=True)
class ChunkTrajectory:
    """A policy chunk as what each arm would do: flange positions in its base frame and the
    normalised hand commands, one row per future control step."""

    start_step: int
    arm_positions: dict[str, np.ndarray]  # side -> (horizon, 3) metres, arm base frame
    hand: dict[str, np.ndarray]  # side -> (horizon, 6), 0..1
    inference_time: float


def chunk_actions(data: Sequence[float], horizon: int, action_dim: int) -> np.ndarray:
    """The (horizon, action_dim) action matrix of an ActionChunk, checked."""
    arr = np.asarray(data, dtype=float).reshape(-1)
    if action_dim != rig.ACTION_DIM:
        raise ValueError(f"action chunk has action_dim {action_dim}, the rig's action has "
                         f"{rig.ACTION_DIM}")
    if horizon <= 0 or arr.size != horizon * action_dim:
        raise ValueError(f"action chunk has {arr.size} values for horizon {horizon} x "
                         f"action_dim {action_dim}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("action chunk has non-finite values")
    return arr.reshape(horizon, action_dim)


def chunk_to_trajectory(data: Sequence[float], horizon: int, action_dim: int, start_step: int,
                        fk: Callable[[str, np.ndarray], np.ndarray],
                        inference_time: float = 0.0) -> ChunkTrajectory:
    """Run forward kinematics ``fk(side, q) -> 4x4`` over every step of a chunk (rig.ACTION_LAYOUT)."""
    actions = chunk_actions(data, horizon, action_dim)
    sl = rig.action_slices()
    arms, hands = {}, {}
    for side in rig.SIDES:
        q = actions[:, sl[f"{side}_arm"]]
        arms[side] = np.array([np.asarray(fk(side, qi))[:3, 3] for qi in q])
        hands[side] = actions[:, sl[f"{side}_hand"]].copy()
    return ChunkTrajectory(int(start_step), arms, hands, float(inference_time))


def arm_base_transform(side: str) -> tuple[np.ndarray, float]:
    """Translation (m) and yaw about world z (rad) of an arm base in the world frame."""
    rig.check_side(side)
    return np.asarray(rig.ARM_BASE_XYZ[side], dtype=float), float(rig.ARM_BASE_YAW[side])


class RateLimiter:
    """Lets a stream through at most ``rate_hz`` times per second (per key), on a given clock."""

    def __init__(self, rate_hz: float) -> None:
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate must be a positive number of Hz, got {rate_hz!r}")
        self.period = 1.0 / float(rate_hz)
        self._next: dict[str, float] = {}

    def ready(self, key: str, now_s: float) -> bool:
        nxt = self._next.get(key)
        if nxt is not None and now_s < nxt:
            return False
        # Keep the cadence when on time, restart it after a pause.
        self._next[key] = now_s + self.period if nxt is None or now_s - nxt > self.period \
            else nxt + self.period
        return True
