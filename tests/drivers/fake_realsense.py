"""A stand-in for the parts of pyrealsense2 the camera driver uses: devices by serial number,
a pipeline that yields colour and depth frames from numpy arrays, align and filter blocks."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np


class FakeFrame:
    def __init__(self, arr: np.ndarray, timestamp: float = 0.0, number: int = 0, pad: int = 0):
        self.arr = np.ascontiguousarray(arr)
        h, w = arr.shape[:2]
        row = arr[0].nbytes
        # rows padded to a stride, as some SDK buffers are
        buf = np.zeros((h, row + pad), dtype=np.uint8)
        buf[:, :row] = self.arr.reshape(h, -1).view(np.uint8)
        self.buf = buf
        self.timestamp = timestamp
        self.number = number

    def __bool__(self):
        return True

    def get_data(self):
        return memoryview(self.buf.reshape(-1))

    def get_width(self):
        return self.arr.shape[1]

    def get_height(self):
        return self.arr.shape[0]

    def get_stride_in_bytes(self):
        return self.buf.shape[1]

    def get_timestamp(self):
        return self.timestamp

    def get_frame_number(self):
        return self.number


class FakeFrameSet:
    def __init__(self, color, depth):
        self.color, self.depth = color, depth

    def get_color_frame(self):
        return self.color

    def get_depth_frame(self):
        return self.depth


class FakeDevice:
    def __init__(self, serial: str, depth_scale: float):
        self.serial, self.depth_scale = serial, depth_scale

    def get_info(self, key):
        assert key == "serial_number"
        return self.serial


def make_fake_rs(serials=("123456789012",), frames=(), depth_scale=0.001, intrinsics=None):
    """A module-like object; ``frames`` is a list of (rgb, raw depth) pairs the pipeline yields."""
    log = SimpleNamespace(enabled=[], filters=[], started=False, stopped=False, device=None)
    devices = [FakeDevice(s, depth_scale) for s in serials]
    queue = list(frames)
    intr = intrinsics or SimpleNamespace(width=640, height=480, fx=615.0, fy=615.5, ppx=320.5,
                                         ppy=239.5, model="distortion.inverse_brown_conrady",
                                         coeffs=[0.0] * 5)

    class Config:
        def enable_device(self, serial):
            log.device = serial

        def enable_stream(self, stream, w, h, fmt, fps):
            log.enabled.append((stream, w, h, fmt, fps))

    class Profile:
        def get_device(self):
            dev = next(d for d in devices if d.serial == log.device)
            return SimpleNamespace(first_depth_sensor=lambda: SimpleNamespace(
                get_depth_scale=lambda: dev.depth_scale))

        def get_stream(self, stream):
            return SimpleNamespace(as_video_stream_profile=lambda: SimpleNamespace(
                get_intrinsics=lambda: intr))

    class Pipeline:
        n = 0

        def start(self, cfg):
            log.started = True
            return Profile()

        def wait_for_frames(self, timeout_ms=1000):
            if not queue:
                raise RuntimeError("Frame didn't arrive within 1000")
            rgb, depth = queue.pop(0)
            Pipeline.n += 1
            return FakeFrameSet(FakeFrame(rgb, 1000.0 + Pipeline.n, Pipeline.n, pad=8),
                                FakeFrame(depth, 1000.0 + Pipeline.n, Pipeline.n))

        def stop(self):
            log.stopped = True

    class Align:
        def __init__(self, to):
            assert to == "color"

        def process(self, frames):
            return frames

    class Filter:
        def __init__(self, name, *args):
            self.name, self.args, self.options = name, args, {}
            log.filters.append(self)

        def set_option(self, key, value):
            self.options[key] = value

        def process(self, frame):
            if self.name == "threshold":  # the one filter whose effect is easy to model
                lo, hi = (int(v * 1000) for v in self.args)
                arr = frame.arr.copy()
                arr[(arr < lo) | (arr > hi)] = 0
                return FakeFrame(arr, frame.timestamp, frame.number)
            return frame

    return SimpleNamespace(
        context=lambda: SimpleNamespace(query_devices=lambda: devices),
        camera_info=SimpleNamespace(serial_number="serial_number"),
        config=Config,
        pipeline=Pipeline,
        align=Align,
        stream=SimpleNamespace(color="color", depth="depth"),
        format=SimpleNamespace(rgb8="rgb8", z16="z16"),
        option=SimpleNamespace(filter_smooth_alpha="alpha", filter_smooth_delta="delta"),
        threshold_filter=lambda lo, hi: Filter("threshold", lo, hi),
        spatial_filter=lambda: Filter("spatial"),
        temporal_filter=lambda: Filter("temporal"),
        hole_filling_filter=lambda mode: Filter("hole_filling", mode),
        log=log,
    )
