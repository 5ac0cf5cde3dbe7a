"""Pre-serialised state messages: fill numbers into a fixed CDR layout instead of building and
serialising a message at every tick.

The sim publishes nine small messages at 100 Hz; building and serialising them the ordinary way
costs more than the physics. A state message's layout never changes (same joint names, same
array lengths), so the bytes are made once with ``hato.graph.msgs.serialize`` and only the
numbers are overwritten afterwards. Publishers take serialised CDR bytes on both backends.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hato.graph import msgs

# Sentinel values that locate each numeric field in the serialised bytes.
_SENTINEL_I32 = 0x5A17C0DE
_SENTINEL_U32 = 0x6B28D1EF


def _sentinel_f64(n: int, k: int) -> np.ndarray:
    return np.array([1.0e-300 * (1.0 + 0.001 * (j + 1) + 0.1 * k) for j in range(n)])


def _sentinel_u16(n: int, k: int) -> np.ndarray:
    return np.array([(40000 + 17 * j + 331 * k) % 65536 for j in range(n)], dtype=np.uint16)


def _get(msg: Any, path: str) -> Any:
    for part in path.split("."):
        msg = getattr(msg, part)
    return msg


def _set(msg: Any, path: str, value: Any) -> None:
    *head, last = path.split(".")
    for part in head:
        msg = getattr(msg, part)
    setattr(msg, last, value)


class CdrTemplate:
    """Serialised bytes of one message with writable views on chosen numeric fields.

    ``fields`` maps a dotted field path to ``("f64", n)`` (a float64 array or, with n = 0, a
    float64 scalar), ``("u16", n)``, ``("i32", 0)`` or ``("u32", 0)``.
    """

    def __init__(self, msg: Any, type_name: str, fields: dict[str, tuple[str, int]]):
        self.type_name = type_name
        probe = msg
        for k, (path, (kind, n)) in enumerate(fields.items()):
            if kind == "f64":
                _set(probe, path, _sentinel_f64(n, k) if n else float(_sentinel_f64(1, k)[0]))
            elif kind == "u16":
                _set(probe, path, _sentinel_u16(n, k))
            elif kind == "i32":
                _set(probe, path, _SENTINEL_I32 + k)
            elif kind == "u32":
                _set(probe, path, _SENTINEL_U32 + k)
            else:
                raise ValueError(f"unknown field kind {kind!r}")
        raw = msgs.serialize(probe, type_name)
        if raw[1] != 1:
            raise RuntimeError("expected little-endian CDR")
        self.buf = bytearray(raw)
        self.views: dict[str, np.ndarray] = {}
        for k, (path, (kind, n)) in enumerate(fields.items()):
            if kind == "f64":
                pat = (_sentinel_f64(n, k) if n else _sentinel_f64(1, k)).astype("<f8")
                dtype, count = "<f8", max(n, 1)
            elif kind == "u16":
                pat, dtype, count = _sentinel_u16(n, k).astype("<u2"), "<u2", n
            elif kind == "i32":
                pat, dtype, count = np.array([_SENTINEL_I32 + k], "<i4"), "<i4", 1
            else:
                pat, dtype, count = np.array([_SENTINEL_U32 + k], "<u4"), "<u4", 1
            needle = pat.tobytes()
            off = raw.find(needle)
            if off < 0 or raw.find(needle, off + 1) >= 0:
                raise RuntimeError(f"cannot locate field {path!r} of {type_name} in its bytes")
            self.views[path] = np.frombuffer(self.buf, dtype=dtype, count=count, offset=off)

    def set_stamp(self, sec: int, nanosec: int, path: str = "header.stamp") -> None:
        self.views[f"{path}.sec"][0] = sec
        self.views[f"{path}.nanosec"][0] = nanosec

    def __setitem__(self, path: str, value: Any) -> None:
        self.views[path][:] = value

    def bytes(self) -> bytes:
        return bytes(self.buf)


def stamp_fields(path: str = "header.stamp") -> dict[str, tuple[str, int]]:
    return {f"{path}.sec": ("i32", 0), f"{path}.nanosec": ("u32", 0)}


def joint_state_template(names: list[str], with_velocity: bool) -> CdrTemplate:
    JointState = msgs.get_message("sensor_msgs/msg/JointState")  # noqa: N806
    m = JointState()
    m.name = list(names)
    fields = {**stamp_fields(), "position": ("f64", len(names))}
    if with_velocity:
        fields["velocity"] = ("f64", len(names))
    return CdrTemplate(m, "sensor_msgs/msg/JointState", fields)


def pose_stamped_template(frame_id: str) -> CdrTemplate:
    m = msgs.get_message("geometry_msgs/msg/PoseStamped")()
    m.header.frame_id = frame_id
    fields = {**stamp_fields()}
    for f in ("x", "y", "z"):
        fields[f"pose.position.{f}"] = ("f64", 0)
    for f in ("x", "y", "z", "w"):
        fields[f"pose.orientation.{f}"] = ("f64", 0)
    return CdrTemplate(m, "geometry_msgs/msg/PoseStamped", fields)


def touch_template(finger_names: list[str], per_finger: int) -> CdrTemplate:
    m = msgs.get_message("hato_msgs/msg/TouchArray")()
    m.finger_names = list(finger_names)
    m.sensors_per_finger = per_finger
    return CdrTemplate(m, "hato_msgs/msg/TouchArray",
                       {**stamp_fields(), "values": ("u16", len(finger_names) * per_finger)})


def clock_template() -> CdrTemplate:
    m = msgs.get_message("rosgraph_msgs/msg/Clock")()
    return CdrTemplate(m, "rosgraph_msgs/msg/Clock", stamp_fields("clock"))
