"""Which hato dataset field becomes which LeRobot feature, with per-element names.

LeRobot policies find their inputs by key (``observation.state``, ``action``) and by dtype
(``video``/``image`` features are camera inputs), so the mapping lives in one table that the
writer, the dataset card and the docs all read.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hato import rig

STATE = "observation.state"
TOUCH = "observation.touch"
ARM_JOINTS = "observation.arm_joints"
ACTION = "action"
TIMESTAMP_NS = "timestamp_ns"
INDEX_KEYS = ("timestamp", "frame_index", "episode_index", "index", "task_index")
STATE_PARTS = ("eef_pose", "hand_joints")  # the proprioception the paper's policy uses


def rgb_key(camera: str) -> str:
    return f"observation.images.{camera}"


def depth_key(camera: str) -> str:
    return f"observation.depth.{camera}"


def eef_names() -> list[str]:
    """Per arm translation (m) and axis-angle rotation (rad) in the arm's base frame."""
    return [f"{s}_eef_{a}" for s in rig.SIDES for a in ("x", "y", "z", "rx", "ry", "rz")]


def hand_joint_names() -> list[str]:
    """Measured hand joint angles, in degrees."""
    return [f"{n}_deg" for s in rig.SIDES for n in rig.hand_joint_names(s)]


def touch_names() -> list[str]:
    """Per side, finger-major, as the TouchArray message lays them out."""
    return [f"{s}_{f}_{k}" for s in rig.SIDES for f in rig.FINGERS
            for k in range(rig.TOUCH_PER_FINGER)]


def arm_joint_names() -> list[str]:
    return [n for s in rig.SIDES for n in rig.arm_joint_names(s)]


def action_names() -> list[str]:
    """One name per action element, in rig.ACTION_LAYOUT order (arms rad, hands 0..1)."""
    out: list[str] = []
    for part, n in rig.ACTION_LAYOUT:
        side, kind = part.split("_", 1)
        names = rig.arm_joint_names(side) if kind == "arm" else [
            f"{j}_norm" for j in rig.hand_joint_names(side)]
        assert len(names) == n, part
        out += names
    return out


@dataclass(frozen=True)
class Column:
    """One LeRobot feature and the hato fields (concatenated in order) it comes from."""

    key: str
    sources: tuple[str, ...]
    dtype: str
    shape: tuple[int, ...]
    names: Any


def lowdim_columns(fields: dict[str, Any]) -> list[Column]:
    """The vector features present in a hato dataset whose ``meta["fields"]`` is ``fields``."""
    cols = []
    state = [f for f in STATE_PARTS if f in fields]
    if state:
        names = (eef_names() if "eef_pose" in state else []) + (
            hand_joint_names() if "hand_joints" in state else [])
        cols.append(Column(STATE, tuple(state), "float32", (len(names),), names))
    if "touch" in fields:
        cols.append(Column(TOUCH, ("touch",), "float32", (len(touch_names()),), touch_names()))
    if "arm_joints" in fields:
        cols.append(Column(ARM_JOINTS, ("arm_joints",), "float32", (2 * rig.ARM_DOF,),
                           arm_joint_names()))
    cols.append(Column(ACTION, ("action",), "float32", (rig.ACTION_DIM,), action_names()))
    cols.append(Column(TIMESTAMP_NS, ("timestamp_ns",), "int64", (1,), None))
    return cols


def index_features() -> dict[str, dict[str, Any]]:
    """The bookkeeping columns every LeRobot dataset has."""
    out = {"timestamp": {"dtype": "float32", "shape": [1], "names": None}}
    for k in INDEX_KEYS[1:]:
        out[k] = {"dtype": "int64", "shape": [1], "names": None}
    return out


def video_info(height: int, width: int, codec: str, fps: int) -> dict[str, Any]:
    return {"video.height": height, "video.width": width, "video.codec": codec,
            "video.pix_fmt": "yuv420p", "video.is_depth_map": False, "video.fps": fps,
            "video.channels": 3, "has_audio": False}


def field_mapping(fields: dict[str, Any], cameras: list[str]) -> list[tuple[str, str]]:
    """(hato field, LeRobot key) for every field of a dataset, for the card and the docs."""
    out = [(src, c.key) for c in lowdim_columns(fields) for src in c.sources]
    for cam in cameras:
        if f"rgb_{cam}" in fields:
            out.append((f"rgb_{cam}", rgb_key(cam)))
        if f"depth_{cam}" in fields:
            out.append((f"depth_{cam}", depth_key(cam)))
    out.append(("episode_index", "episode_index"))
    return out
