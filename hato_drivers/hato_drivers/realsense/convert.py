"""RealSense frames to ROS message contents: checked arrays, CameraInfo, compressed images.

No device and no middleware here: the functions take numpy arrays and intrinsics-shaped objects
(anything with pyrealsense2's ``width, height, fx, fy, ppx, ppy, model, coeffs``), so the whole
conversion is tested without a camera.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hato import rig

COLOR_ENCODING = "rgb8"
DEPTH_ENCODING = "16UC1"  # millimetres

# pyrealsense2 distortion model -> (ROS distortion_model, number of coefficients)
_DISTORTION = {
    "none": ("plumb_bob", 5),
    "brown_conrady": ("plumb_bob", 5),
    "modified_brown_conrady": ("plumb_bob", 5),
    "inverse_brown_conrady": ("plumb_bob", 5),
    "kannala_brandt4": ("equidistant", 4),
}


def frame_to_array(frame: Any, dtype: Any, channels: int) -> np.ndarray:
    """A (pyrealsense2-shaped) video frame's buffer as an HxW[xC] array, copied.

    The copy matters: the SDK recycles the buffer once the frame is released.
    """
    h, w = int(frame.get_height()), int(frame.get_width())
    stride = int(frame.get_stride_in_bytes()) if hasattr(frame, "get_stride_in_bytes") else 0
    buf = np.frombuffer(memoryview(frame.get_data()).cast("B"), dtype=np.uint8)
    row = w * channels * np.dtype(dtype).itemsize
    stride = stride or row
    if stride < row or buf.size < stride * h:
        raise ValueError(f"frame buffer ({buf.size} bytes, stride {stride}) does not fit {h}x{w}")
    rows = buf[: stride * h].reshape(h, stride)[:, :row]
    arr = np.ascontiguousarray(rows).view(dtype)
    return arr.reshape((h, w, channels) if channels > 1 else (h, w)).copy()


def check_color(rgb: np.ndarray, size: tuple[int, int] | None = None) -> np.ndarray:
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"colour frame must be HxWx3 uint8 (rgb8), got {rgb.shape} {rgb.dtype}")
    if size is not None and rgb.shape[:2] != tuple(size):
        raise ValueError(f"colour frame is {rgb.shape[:2]}, the stream was set to {tuple(size)}")
    return rgb


def check_depth(depth: np.ndarray, size: tuple[int, int] | None = None) -> np.ndarray:
    depth = np.asarray(depth)
    if depth.dtype != np.uint16 or depth.ndim != 2:
        raise ValueError(f"depth frame must be HxW uint16, got {depth.shape} {depth.dtype}")
    if size is not None and depth.shape != tuple(size):
        raise ValueError(f"depth frame is {depth.shape}, aligned to a {tuple(size)} colour frame?")
    return depth


def depth_to_mm(raw: np.ndarray, depth_scale_m: float) -> np.ndarray:
    """z16 device units to millimetres (uint16, saturating): most cameras already use 1 mm."""
    if not np.isfinite(depth_scale_m) or depth_scale_m <= 0:
        raise ValueError(f"depth scale must be a positive number of metres, got {depth_scale_m}")
    raw = np.asarray(raw, dtype=np.uint16)
    if abs(depth_scale_m - 0.001) < 1e-9:
        return raw
    mm = np.rint(raw.astype(np.float64) * (depth_scale_m * 1000.0))
    return np.clip(mm, 0, np.iinfo(np.uint16).max).astype(np.uint16)


@dataclass
class CameraInfoFields:
    """The contents of a sensor_msgs/CameraInfo (row-major K 3x3, R 3x3, P 3x4)."""

    width: int
    height: int
    distortion_model: str
    d: list[float]
    k: list[float]
    r: list[float] = field(default_factory=lambda: [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0])
    p: list[float] = field(default_factory=list)


def _model_name(model: Any) -> str:
    # pyrealsense2 enums print as "distortion.inverse_brown_conrady"
    name = getattr(model, "name", None) or str(model)
    return name.split(".")[-1].lower()


def camera_info_from_intrinsics(intr: Any) -> CameraInfoFields:
    """CameraInfo from the colour stream's intrinsics (depth is aligned to colour, so it shares
    them)."""
    fx, fy, cx, cy = (float(intr.fx), float(intr.fy), float(intr.ppx), float(intr.ppy))
    w, h = int(intr.width), int(intr.height)
    if not all(np.isfinite([fx, fy, cx, cy])) or fx <= 0 or fy <= 0 or w <= 0 or h <= 0:
        raise ValueError(f"invalid intrinsics: {w}x{h}, fx={fx}, fy={fy}, cx={cx}, cy={cy}")
    model = _model_name(intr.model)
    if model not in _DISTORTION:
        raise ValueError(f"distortion model {model!r} has no CameraInfo equivalent")
    ros_model, n = _DISTORTION[model]
    coeffs = [float(c) for c in list(intr.coeffs)[:n]]
    coeffs += [0.0] * (n - len(coeffs))
    if model == "none":
        coeffs = [0.0] * n
    return CameraInfoFields(
        width=w,
        height=h,
        distortion_model=ros_model,
        d=coeffs,
        k=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        p=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    )


def fill_camera_info(msg: Any, info: CameraInfoFields, stamp: Any = None, frame_id: str = "") -> Any:
    """Copy the fields into a CameraInfo message (any backend's)."""
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.width, msg.height = info.width, info.height
    msg.distortion_model = info.distortion_model
    msg.d = list(info.d)
    msg.k = list(info.k)
    msg.r = list(info.r)
    msg.p = list(info.p)
    return msg


def compress_color_jpeg(rgb: np.ndarray, quality: int = 90) -> tuple[str, bytes]:
    """JPEG bytes and the CompressedImage ``format`` string image_transport uses."""
    import cv2

    if not 1 <= int(quality) <= 100:
        raise ValueError(f"jpeg quality must be 1..100, got {quality}")
    rgb = check_color(rgb)
    ok, buf = cv2.imencode(".jpg", rgb[:, :, ::-1], [int(cv2.IMWRITE_JPEG_QUALITY), int(quality)])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return f"{COLOR_ENCODING}; jpeg compressed bgr8", buf.tobytes()


def compress_depth_png(depth: np.ndarray, level: int = 1) -> tuple[str, bytes]:
    """Lossless 16-bit PNG of a depth image (millimetres)."""
    import cv2

    depth = check_depth(depth)
    ok, buf = cv2.imencode(".png", depth, [int(cv2.IMWRITE_PNG_COMPRESSION), int(level)])
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return f"{DEPTH_ENCODING}; png compressed", buf.tobytes()


def camera_frame_id(camera: str) -> str:
    """The optical frame of a rig camera, e.g. ``head_color_optical_frame``."""
    if camera not in rig.CAMERAS:
        raise ValueError(f"camera must be one of {rig.CAMERAS}, got {camera!r}")
    return f"{camera}_color_optical_frame"
