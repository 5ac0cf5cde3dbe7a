"""Policy observations: the rig's latest readings -> a dict of arrays in the dataset's units, and
that dict <-> ``hato_msgs/PolicyObservation``.

Units and layouts are the dataset's (:mod:`hato.data.build`): ``eef_pose`` (12) per arm
translation + axis-angle, ``hand_joints`` (12) degrees, ``touch`` (60) raw, ``arm_joints`` (12)
rad, ``rgb_<camera>`` (H, W, 3) uint8, ``depth_<camera>`` (H, W) uint16 mm, images resized with
the dataset's own resize to the size the checkpoint was trained on.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hato import rig
from hato.data.build import _resize as resize_like_the_dataset
from hato.data.resample import quat_to_rotvec
from hato.graph import convert
from hato.graph.msgs import get_message

STATE_FIELDS = ("eef_pose", "hand_joints", "touch", "arm_joints")
# Per-side pieces the node keeps, and the width of each.
PIECES = {"eef_pose": rig.EEF_POSE_DIM, "hand_joints": rig.HAND_DOF,
          "touch": rig.TOUCH_PER_HAND, "arm_joints": rig.ARM_DOF}
DEFAULT_MAX_AGE_S = 0.5  # the dataset's max_staleness_s


@dataclass(frozen=True)
class ObservationSpec:
    """What a checkpoint needs: its observation fields and its image size (H, W)."""

    fields: tuple[str, ...]
    image_size: tuple[int, int]

    def __post_init__(self) -> None:
        for f in self.fields:
            kind, _, cam = f.partition("_")
            if f not in STATE_FIELDS and not (kind in ("rgb", "depth") and cam in rig.CAMERAS):
                raise ValueError(f"unknown observation field {f!r}; known: {STATE_FIELDS} and "
                                 f"rgb_/depth_ + one of {rig.CAMERAS}")
        h, w = self.image_size
        if h < 1 or w < 1:
            raise ValueError(f"image size must be positive, got {self.image_size}")

    @property
    def cameras(self) -> list[str]:
        """Cameras any image field uses, in rig order."""
        return [c for c in rig.CAMERAS if f"rgb_{c}" in self.fields or f"depth_{c}" in self.fields]

    @property
    def wants_rgb(self) -> bool:
        return any(f.startswith("rgb_") for f in self.fields)

    @property
    def wants_depth(self) -> bool:
        return any(f.startswith("depth_") for f in self.fields)

    @classmethod
    def of(cls, runner: Any) -> ObservationSpec:
        return cls(tuple(runner.obs_fields), tuple(int(v) for v in runner.image_size))


class MissingObservation(ValueError):
    """Some reading the policy needs has not arrived, or is too old."""


class RigReadings:
    """The newest reading of each piece with the time it arrived (seconds, any clock)."""

    def __init__(self) -> None:
        self._latest: dict[str, tuple[float, np.ndarray]] = {}

    def set(self, key: str, value: np.ndarray, t: float) -> None:
        self._latest[key] = (t, value)

    def get(self, key: str) -> np.ndarray | None:
        item = self._latest.get(key)
        return None if item is None else item[1]

    def age(self, key: str, now: float) -> float:
        """Seconds since ``key`` last arrived (inf when it never did)."""
        item = self._latest.get(key)
        return math.inf if item is None else now - item[0]

    def clear(self, before: float | None = None) -> None:
        """Forget every reading, or (``before``) those that arrived before that time."""
        if before is None:
            self._latest.clear()
        else:
            self._latest = {k: v for k, v in self._latest.items() if v[0] >= before}

    def _fresh(self, key: str, now: float, max_age: float, missing: list[str]) -> Any:
        item = self._latest.get(key)
        if item is None:
            missing.append(f"{key} (never received)")
            return None
        if now - item[0] > max_age:
            missing.append(f"{key} ({now - item[0]:.2f} s old)")
            return None
        return item[1]

    def assemble(self, spec: ObservationSpec, now: float,
                 max_age: float = DEFAULT_MAX_AGE_S) -> dict[str, np.ndarray]:
        """The observation ``spec`` needs (no resizing yet); MissingObservation names every
        reading that is absent or older than ``max_age``."""
        missing: list[str] = []
        out: dict[str, np.ndarray] = {}
        for f in spec.fields:
            if f in STATE_FIELDS:
                parts = [self._fresh(f"{s}_{f}", now, max_age, missing) for s in rig.SIDES]
                if all(p is not None for p in parts):
                    out[f] = np.concatenate(parts).astype(np.float32)
            else:
                v = self._fresh(f, now, max_age, missing)
                if v is not None:
                    out[f] = v
        if missing:
            raise MissingObservation("observation incomplete: " + ", ".join(missing))
        return out

    def measured_action(self) -> np.ndarray | None:
        """The measured joints in the action's layout (arms rad, hands 0..1), for holding."""
        out = np.zeros(rig.ACTION_DIM)
        sl = rig.action_slices()
        for s in rig.SIDES:
            arm, hand = self.get(f"{s}_arm_joints"), self.get(f"{s}_hand_joints")
            if arm is None or hand is None:
                return None
            out[sl[f"{s}_arm"]] = arm
            out[sl[f"{s}_hand"]] = rig.hand_deg_to_norm(hand)
        return out


# --- rig messages -> pieces -----------------------------------------------------------------
def eef_pose_piece(msg: Any) -> np.ndarray:
    """PoseStamped -> translation + axis-angle (6), as the dataset stores it."""
    p, o = msg.pose.position, msg.pose.orientation
    v = np.array([p.x, p.y, p.z])
    q = np.array([o.x, o.y, o.z, o.w])
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(q))):
        raise ValueError("EEF pose has non-finite values")
    return np.concatenate([v, quat_to_rotvec(q)])


def hand_joints_piece(msg: Any, side: str) -> np.ndarray:
    """Hand JointState (rad) -> degrees in hato.rig order."""
    q = convert.joint_positions(msg, rig.hand_joint_names(side))
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{side} hand joint state has non-finite positions")
    return np.rad2deg(q)


def arm_joints_piece(msg: Any, side: str) -> np.ndarray:
    q = convert.joint_positions(msg, rig.arm_joint_names(side))
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{side} arm joint state has non-finite positions")
    return q


def touch_piece(msg: Any) -> np.ndarray:
    v = np.asarray(msg.values, dtype=np.float64).reshape(-1)
    if v.shape != (rig.TOUCH_PER_HAND,) or not np.all(np.isfinite(v)):
        raise ValueError(f"touch array must be {rig.TOUCH_PER_HAND} finite values, got "
                         f"{v.size}")
    return v


# --- images ---------------------------------------------------------------------------------
def fit_image(img: np.ndarray, size: tuple[int, int], depth: bool) -> np.ndarray:
    """An image at the checkpoint's size, resized exactly as the dataset builder does."""
    want = 2 if depth else 3
    if img.ndim != want or (not depth and img.shape[2] != 3):
        raise ValueError(f"{'depth' if depth else 'colour'} image has shape {img.shape}")
    return np.ascontiguousarray(resize_like_the_dataset(img, size, depth))


def fit_observation(obs: dict[str, np.ndarray], spec: ObservationSpec) -> dict[str, np.ndarray]:
    """The observation with every image at the checkpoint's size (what the server gets after
    decoding; used where the model runs in the policy node itself)."""
    return {f: (fit_image(v, spec.image_size, f.startswith("depth_"))
                if f.startswith(("rgb_", "depth_")) else v) for f, v in obs.items()}


# --- dict of arrays <-> PolicyObservation ---------------------------------------------------
def encode(step: int, obs: dict[str, np.ndarray], spec: ObservationSpec,
           prefix: np.ndarray | None = None, stamp: Any = None) -> Any:
    """A PolicyObservation carrying what ``spec`` needs (images resized to its size)."""
    msg = get_message("hato_msgs/msg/PolicyObservation")()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.step = int(step)
    for f in STATE_FIELDS:
        if f in obs:
            setattr(msg, f, np.asarray(obs[f], dtype=np.float32).reshape(-1))
    cams = spec.cameras
    msg.camera_names = list(cams)
    # One image per camera in each list that is used at all; an empty (0x0) image stands for a
    # camera whose colour (or depth) the checkpoint does not use.
    Image = get_message("sensor_msgs/msg/Image")  # noqa: N806
    for kind, enc, attr, wanted in (("rgb", "rgb8", "color", spec.wants_rgb),
                                    ("depth", "16UC1", "depth", spec.wants_depth)):
        if not wanted:
            continue
        imgs = []
        for c in cams:
            f = f"{kind}_{c}"
            if f in spec.fields:
                imgs.append(convert.numpy_to_image(fit_image(obs[f], spec.image_size,
                                                             kind == "depth"), enc, stamp))
            else:
                imgs.append(Image())
        setattr(msg, attr, imgs)
    if prefix is not None and len(prefix):
        p = np.asarray(prefix, dtype=np.float32)
        if p.ndim != 2 or p.shape[1] != rig.ACTION_DIM:
            raise ValueError(f"prefix must be (d, {rig.ACTION_DIM}), got {p.shape}")
        msg.prefix_length = int(p.shape[0])
        msg.prefix = p.reshape(-1)
    return msg


def _state(msg: Any, field_name: str) -> np.ndarray:
    v = np.asarray(getattr(msg, field_name), dtype=np.float32).reshape(-1)
    want = 2 * PIECES[field_name]
    if v.shape != (want,):
        raise ValueError(f"observation field {field_name} has {v.size} values, expected {want}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"observation field {field_name} has non-finite values")
    return v


def decode(msg: Any, spec: ObservationSpec) -> tuple[int, dict[str, np.ndarray],
                                                     np.ndarray | None]:
    """(step, obs, prefix) from a PolicyObservation: exactly the fields ``spec`` needs, images
    at its size. ValueError names a missing or misshaped field."""
    obs: dict[str, np.ndarray] = {}
    names = list(msg.camera_names)
    color, depth = list(msg.color), list(msg.depth)
    for lst, what in ((color, "colour"), (depth, "depth")):
        if lst and len(lst) != len(names):
            raise ValueError(f"observation has {len(lst)} {what} images for {len(names)} "
                             f"cameras {names}")
    for f in spec.fields:
        if f in STATE_FIELDS:
            obs[f] = _state(msg, f)
            continue
        kind, _, cam = f.partition("_")
        images = color if kind == "rgb" else depth
        if cam not in names or not images or int(images[names.index(cam)].width) == 0:
            raise ValueError(f"observation field {f} missing (cameras sent: {names}, "
                             f"{len(color)} colour, {len(depth)} depth)")
        img = convert.image_to_numpy(images[names.index(cam)])
        obs[f] = fit_image(img, spec.image_size, kind == "depth")
    prefix = None
    n = int(msg.prefix_length)
    if n:
        p = np.asarray(msg.prefix, dtype=np.float32)
        if p.size != n * rig.ACTION_DIM:
            raise ValueError(f"observation prefix has {p.size} values for {n} rows of "
                             f"{rig.ACTION_DIM}")
        if not np.all(np.isfinite(p)):
            raise ValueError("observation prefix has non-finite values")
        prefix = p.reshape(n, rig.ACTION_DIM)
    return int(msg.step), obs, prefix


def inpaint_prefix_length(latency_s: float, rate_hz: float, horizon: int,
                          extra: int = 1) -> int:
    """d = the measured latency in control steps (rounded up) plus ``extra``, below horizon."""
    if not math.isfinite(latency_s) or latency_s < 0:
        latency_s = 0.0
    return int(min(max(math.ceil(latency_s * rate_hz - 1e-9) + extra, 0), horizon - 1))


def split_action(action: Sequence[float]) -> dict[str, np.ndarray]:
    """24-D action -> per part: ``left_arm`` rad, ``left_hand`` 0..1, ..."""
    a = np.asarray(action, dtype=np.float64).reshape(-1)
    return {name: a[sl] for name, sl in rig.action_slices().items()}
