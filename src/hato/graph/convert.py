"""numpy helpers for messages, on both backends (rclpy's arrays and ours)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from hato.graph.msgs import get_message

# encoding -> (dtype, channels)
IMAGE_ENCODINGS: dict[str, tuple[Any, int]] = {
    "rgb8": (np.uint8, 3),
    "bgr8": (np.uint8, 3),
    "rgba8": (np.uint8, 4),
    "bgra8": (np.uint8, 4),
    "mono8": (np.uint8, 1),
    "8UC1": (np.uint8, 1),
    "8UC3": (np.uint8, 3),
    "mono16": (np.uint16, 1),
    "16UC1": (np.uint16, 1),
    "32FC1": (np.float32, 1),
}


def stamp_to_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Any:
    msg = get_message("builtin_interfaces/msg/Time")()
    msg.sec, msg.nanosec = divmod(int(ns), 1_000_000_000)
    return msg


def now_ns(node: Any) -> int:
    return int(node.get_clock().now().nanoseconds)


def image_to_numpy(msg: Any) -> np.ndarray:
    """An Image as an HxW or HxWxC array (a view where the buffer allows)."""
    try:
        dtype, channels = IMAGE_ENCODINGS[msg.encoding]
    except KeyError:
        raise ValueError(f"unsupported image encoding {msg.encoding!r}; known: "
                         f"{', '.join(IMAGE_ENCODINGS)}") from None
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    buf = np.frombuffer(memoryview(msg.data), dtype=np.uint8)
    row = int(msg.width) * channels * dt.itemsize
    if int(msg.step) < row or buf.size < int(msg.step) * int(msg.height):
        raise ValueError(
            f"image data does not fit {msg.height}x{msg.width} {msg.encoding} "
            f"(step {msg.step}, {buf.size} bytes)"
        )
    rows = buf[: int(msg.step) * int(msg.height)].reshape(int(msg.height), int(msg.step))[:, :row]
    arr = np.ascontiguousarray(rows).view(dt) if int(msg.step) != row else rows.reshape(-1).view(dt)
    shape = (int(msg.height), int(msg.width)) + ((channels,) if channels > 1 else ())
    return arr.reshape(shape)


def numpy_to_image(arr: np.ndarray, encoding: str, stamp: Any = None, frame_id: str = "") -> Any:
    """An Image from an HxW or HxWxC array in ``encoding``."""
    if encoding not in IMAGE_ENCODINGS:
        raise ValueError(f"unsupported image encoding {encoding!r}")
    dtype, channels = IMAGE_ENCODINGS[encoding]
    arr = np.asarray(arr)
    if arr.dtype != dtype:
        raise ValueError(f"{encoding} needs dtype {np.dtype(dtype).name}, got {arr.dtype}")
    if (channels == 1 and arr.ndim != 2) or (channels > 1 and (arr.ndim != 3 or arr.shape[2] != channels)):
        raise ValueError(f"{encoding} needs shape HxW{'' if channels == 1 else f'x{channels}'}, got {arr.shape}")
    msg = get_message("sensor_msgs/msg/Image")()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(arr.shape[0]), int(arr.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = 0
    msg.step = int(arr.shape[1]) * channels * arr.dtype.itemsize
    data = np.ascontiguousarray(arr).reshape(-1).view(np.uint8)
    msg.data = data if hasattr(msg.data, "dtype") else data.tobytes()
    return msg


def joint_state(names: list[str], position: Any, velocity: Any = None, effort: Any = None,
                stamp: Any = None, frame_id: str = "") -> Any:
    msg = get_message("sensor_msgs/msg/JointState")()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = _float_array(position, msg)
    if velocity is not None:
        msg.velocity = _float_array(velocity, msg)
    if effort is not None:
        msg.effort = _float_array(effort, msg)
    return msg


def _float_array(values: Any, msg: Any) -> Any:
    """float64 values in the form the backend's message takes (numpy here, a list for rclpy)."""
    arr = np.array(values, dtype=np.float64).reshape(-1)
    return arr if hasattr(msg.position, "dtype") else arr.tolist()


def joint_positions(msg: Any, names: list[str]) -> np.ndarray:
    """Positions of ``names`` from a JointState, in that order; KeyError naming a missing joint."""
    pos = np.asarray(msg.position, dtype=float)
    if not msg.name:
        if pos.size != len(names):
            raise ValueError(f"JointState without names has {pos.size} positions, expected {len(names)}")
        return pos.copy()
    index = {n: i for i, n in enumerate(msg.name)}
    try:
        return np.array([pos[index[n]] for n in names])
    except KeyError as exc:
        raise KeyError(f"JointState has no joint {exc.args[0]!r} (has {list(msg.name)})") from None
    except IndexError:
        raise ValueError("JointState has fewer positions than names") from None


def quat_to_matrix(q: Any) -> np.ndarray:
    """Rotation matrix of a quaternion with x, y, z, w fields (normalised first)."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    n = np.sqrt(x * x + y * y + z * z + w * w)
    if not np.isfinite(n) or n < 1e-12:
        raise ValueError(f"invalid quaternion ({x}, {y}, {z}, {w})")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """(x, y, z, w) of a rotation matrix, w >= 0."""
    R = np.asarray(R, dtype=float)
    t = np.trace(R)
    if t > 0:
        s = np.sqrt(t + 1.0) * 2
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = [0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = [(R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s, (R[1, 0] - R[0, 1]) / s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def pose_to_matrix(pose: Any) -> np.ndarray:
    """4x4 transform of a geometry_msgs/Pose (or PoseStamped)."""
    pose = getattr(pose, "pose", pose)
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix(pose.orientation)
    T[:3, 3] = [pose.position.x, pose.position.y, pose.position.z]
    if not np.all(np.isfinite(T)):
        raise ValueError("pose has non-finite values")
    return T


def matrix_to_pose(T: np.ndarray) -> Any:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError("expected a finite 4x4 transform")
    pose = get_message("geometry_msgs/msg/Pose")()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in T[:3, 3])
    q = matrix_to_quat(T[:3, :3])
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (float(v) for v in q)
    return pose


def pose_stamped(T: np.ndarray, frame_id: str, stamp: Any = None) -> Any:
    msg = get_message("geometry_msgs/msg/PoseStamped")()
    msg.pose = matrix_to_pose(T)
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    return msg


def wall_ns() -> int:
    return time.time_ns()
