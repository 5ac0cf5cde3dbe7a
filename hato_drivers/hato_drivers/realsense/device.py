"""One RealSense camera by serial number: colour rgb8 + z16 depth aligned to colour, filters.

HARDWARE ONLY for the real thing: pyrealsense2 is imported lazily (``pip install '.[hw]'``). The
module is passed in (``rs=``) so that tests drive this code with a stand-in for the SDK.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hato_drivers.realsense import convert

# Filters in the order they are applied to the aligned depth frame.
FILTER_ORDER = ("threshold", "spatial", "temporal", "hole_filling")


def parse_filters(value: str | Sequence[str]) -> list[str]:
    """``"spatial,temporal"`` or a list -> checked names, in the order they will run."""
    names = [v.strip() for v in value.split(",")] if isinstance(value, str) else list(value)
    names = [n for n in names if n]
    unknown = [n for n in names if n not in FILTER_ORDER]
    if unknown:
        raise ValueError(f"unknown depth filter(s) {unknown}; choose from {list(FILTER_ORDER)}")
    return [n for n in FILTER_ORDER if n in names]


@dataclass
class FilterOptions:
    min_distance_m: float = 0.1  # threshold filter
    max_distance_m: float = 2.0
    spatial_alpha: float = 0.5
    spatial_delta: float = 20.0
    temporal_alpha: float = 0.4
    temporal_delta: float = 20.0
    hole_filling_mode: int = 1  # 0 fill from left, 1 farthest from around, 2 nearest from around

    def validate(self) -> FilterOptions:
        if not 0 <= self.min_distance_m < self.max_distance_m:
            raise ValueError(
                f"depth threshold needs 0 <= min < max, got {self.min_distance_m}, "
                f"{self.max_distance_m} m"
            )
        for name in ("spatial_alpha", "temporal_alpha"):
            if not 0 < getattr(self, name) <= 1:
                raise ValueError(f"{name} must be in (0, 1], got {getattr(self, name)}")
        if self.hole_filling_mode not in (0, 1, 2):
            raise ValueError(f"hole_filling_mode must be 0, 1 or 2, got {self.hole_filling_mode}")
        return self


@dataclass
class CameraFrame:
    color: np.ndarray  # HxWx3 uint8 rgb
    depth_mm: np.ndarray  # HxW uint16, aligned to colour
    timestamp_ms: float  # device timestamp of the colour frame
    frame_number: int


def import_realsense() -> Any:
    try:
        import pyrealsense2 as rs
    except ImportError as e:
        raise ImportError(
            "the camera driver needs pyrealsense2 (and the system libusb-1.0): pip install '.[hw]'"
        ) from e
    return rs


def connected_serials(rs: Any) -> list[str]:
    ctx = rs.context()
    return [d.get_info(rs.camera_info.serial_number) for d in ctx.query_devices()]


@dataclass
class RealSenseCamera:
    serial: str
    width: int = 640
    height: int = 480
    fps: int = 30
    filters: list[str] = field(default_factory=list)
    options: FilterOptions = field(default_factory=FilterOptions)
    rs: Any = None

    def __post_init__(self) -> None:
        self.serial = str(self.serial).strip()
        if not self.serial:
            raise ValueError("camera serial is empty: set the serial parameter (rs-enumerate-devices)")
        if self.width <= 0 or self.height <= 0 or self.fps <= 0:
            raise ValueError(f"bad stream settings {self.width}x{self.height} @ {self.fps} fps")
        self.filters = parse_filters(self.filters)
        self.options.validate()
        self._pipeline = None

    def start(self) -> None:
        rs = self.rs = self.rs or import_realsense()
        serials = connected_serials(rs)
        if self.serial not in serials:
            raise RuntimeError(
                f"RealSense camera with serial {self.serial} is not connected "
                f"(connected: {', '.join(serials) or 'none'})"
            )
        cfg = rs.config()
        cfg.enable_device(self.serial)
        cfg.enable_stream(rs.stream.color, self.width, self.height, rs.format.rgb8, self.fps)
        cfg.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, self.fps)
        pipeline = rs.pipeline()
        profile = pipeline.start(cfg)
        self._pipeline = pipeline
        self._align = rs.align(rs.stream.color)
        self.depth_scale_m = float(profile.get_device().first_depth_sensor().get_depth_scale())
        color_profile = profile.get_stream(rs.stream.color).as_video_stream_profile()
        self.intrinsics = color_profile.get_intrinsics()
        self._blocks = [self._make_filter(rs, name) for name in self.filters]

    def _make_filter(self, rs: Any, name: str) -> Any:
        o, opt = self.options, rs.option
        if name == "threshold":
            return rs.threshold_filter(o.min_distance_m, o.max_distance_m)
        if name == "spatial":
            f = rs.spatial_filter()
            f.set_option(opt.filter_smooth_alpha, o.spatial_alpha)
            f.set_option(opt.filter_smooth_delta, o.spatial_delta)
            return f
        if name == "temporal":
            f = rs.temporal_filter()
            f.set_option(opt.filter_smooth_alpha, o.temporal_alpha)
            f.set_option(opt.filter_smooth_delta, o.temporal_delta)
            return f
        return rs.hole_filling_filter(o.hole_filling_mode)

    def camera_info(self) -> convert.CameraInfoFields:
        if self._pipeline is None:
            raise RuntimeError("camera not started")
        return convert.camera_info_from_intrinsics(self.intrinsics)

    def read(self, timeout_ms: int = 1000) -> CameraFrame:
        """Wait for the next colour+depth pair; depth aligned to colour and filtered."""
        if self._pipeline is None:
            raise RuntimeError("camera not started")
        frames = self._pipeline.wait_for_frames(timeout_ms)
        aligned = self._align.process(frames)
        color = aligned.get_color_frame()
        depth = aligned.get_depth_frame()
        if not color or not depth:
            raise RuntimeError(f"camera {self.serial}: incomplete frame set")
        for block in self._blocks:
            depth = block.process(depth)
            if hasattr(depth, "as_depth_frame"):  # filters hand back a plain frame
                depth = depth.as_depth_frame()
        rgb = convert.check_color(convert.frame_to_array(color, np.uint8, 3),
                                  (self.height, self.width))
        raw = convert.check_depth(convert.frame_to_array(depth, np.uint16, 1),
                                  (self.height, self.width))
        return CameraFrame(rgb, convert.depth_to_mm(raw, self.depth_scale_m),
                           float(color.get_timestamp()), int(color.get_frame_number()))

    def stop(self) -> None:
        if self._pipeline is not None:
            try:
                self._pipeline.stop()
            finally:
                self._pipeline = None
