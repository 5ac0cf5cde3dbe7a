"""RealSense conversion and device logic, without a camera."""

from __future__ import annotations

import sys
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from fake_realsense import FakeFrame, make_fake_rs
from hato_drivers.realsense import convert
from hato_drivers.realsense.device import (
    FilterOptions,
    RealSenseCamera,
    import_realsense,
    parse_filters,
)

H, W = 480, 640


def _images(seed=0):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, size=(H, W, 3), dtype=np.uint8)
    depth = rng.integers(0, 4000, size=(H, W), dtype=np.uint16)
    return rgb, depth


def test_frame_buffers_with_row_padding_become_exact_arrays():
    rgb, depth = _images()
    got = convert.frame_to_array(FakeFrame(rgb, pad=16), np.uint8, 3)
    np.testing.assert_array_equal(got, rgb)
    got_d = convert.frame_to_array(FakeFrame(depth), np.uint16, 1)
    np.testing.assert_array_equal(got_d, depth)
    assert got_d.dtype == np.uint16 and got_d.shape == (H, W)


def test_color_and_depth_checks_name_the_problem():
    rgb, depth = _images()
    with pytest.raises(ValueError, match="rgb8"):
        convert.check_color(rgb.astype(np.float32))
    with pytest.raises(ValueError, match="stream was set"):
        convert.check_color(rgb, (240, 320))
    with pytest.raises(ValueError, match="uint16"):
        convert.check_depth(depth.astype(np.int32))


def test_depth_scale_conversion_to_millimetres():
    raw = np.array([[0, 1000, 65535]], dtype=np.uint16)
    np.testing.assert_array_equal(convert.depth_to_mm(raw, 0.001), raw)
    np.testing.assert_array_equal(convert.depth_to_mm(raw, 0.0001), [[0, 100, 6554]])
    np.testing.assert_array_equal(convert.depth_to_mm(raw, 0.002), [[0, 2000, 65535]])
    with pytest.raises(ValueError, match="depth scale"):
        convert.depth_to_mm(raw, 0.0)


def test_camera_info_from_intrinsics():
    intr = SimpleNamespace(width=640, height=480, fx=600.0, fy=601.0, ppx=321.0, ppy=241.0,
                           model="distortion.brown_conrady", coeffs=[0.1, -0.2, 0.001, 0.002, 0.03])
    info = convert.camera_info_from_intrinsics(intr)
    assert (info.width, info.height, info.distortion_model) == (640, 480, "plumb_bob")
    assert info.k == [600.0, 0, 321.0, 0, 601.0, 241.0, 0, 0, 1]
    assert info.p == [600.0, 0, 321.0, 0, 0, 601.0, 241.0, 0, 0, 0, 1, 0]
    assert info.d == [0.1, -0.2, 0.001, 0.002, 0.03]
    assert info.r == [1, 0, 0, 0, 1, 0, 0, 0, 1]
    # an enum-like model with .name works too; "none" gives zero distortion
    intr.model = SimpleNamespace(name="none")
    assert convert.camera_info_from_intrinsics(intr).d == [0.0] * 5
    intr.model = "distortion.ftheta"
    with pytest.raises(ValueError, match="ftheta"):
        convert.camera_info_from_intrinsics(intr)
    intr.model, intr.fx = "distortion.none", float("nan")
    with pytest.raises(ValueError, match="invalid intrinsics"):
        convert.camera_info_from_intrinsics(intr)


def test_compressed_colour_and_depth_decode_back():
    rgb, depth = _images()
    rgb = cv2.GaussianBlur(rgb, (9, 9), 3)  # natural-ish image so JPEG error stays small
    fmt, data = convert.compress_color_jpeg(rgb, quality=95)
    assert fmt == "rgb8; jpeg compressed bgr8"
    back = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]
    assert np.abs(back.astype(int) - rgb.astype(int)).mean() < 3.0
    fmt, data = convert.compress_depth_png(depth)
    assert fmt.startswith("16UC1")
    np.testing.assert_array_equal(
        cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED), depth)


def test_filter_parameter_parsing():
    assert parse_filters("temporal, threshold") == ["threshold", "temporal"]
    assert parse_filters([]) == [] and parse_filters("") == []
    with pytest.raises(ValueError, match="unknown depth filter.*decimation"):
        parse_filters("decimation")
    with pytest.raises(ValueError, match="threshold"):
        FilterOptions(min_distance_m=2.0, max_distance_m=1.0).validate()


def test_missing_camera_names_the_serial():
    rs = make_fake_rs(serials=["111111111111"])
    cam = RealSenseCamera("222222222222", rs=rs)
    with pytest.raises(RuntimeError, match="serial 222222222222 is not connected.*111111111111"):
        cam.start()
    cam = RealSenseCamera("222222222222", rs=make_fake_rs(serials=[]))
    with pytest.raises(RuntimeError, match="222222222222.*connected: none"):
        cam.start()
    with pytest.raises(ValueError, match="serial is empty"):
        RealSenseCamera("  ", rs=rs)


def test_camera_streams_aligned_filtered_frames():
    rgb, depth = _images()
    rs = make_fake_rs(frames=[(rgb, depth)], depth_scale=0.001)
    cam = RealSenseCamera("123456789012", filters=["threshold", "spatial"],
                          options=FilterOptions(min_distance_m=0.5, max_distance_m=3.0), rs=rs)
    cam.start()
    assert rs.log.device == "123456789012"
    assert ("color", 640, 480, "rgb8", 30) in rs.log.enabled
    assert ("depth", 640, 480, "z16", 30) in rs.log.enabled
    frame = cam.read()
    np.testing.assert_array_equal(frame.color, rgb)
    expect = depth.copy()
    expect[(expect < 500) | (expect > 3000)] = 0
    np.testing.assert_array_equal(frame.depth_mm, expect)
    assert frame.frame_number >= 1
    assert cam.camera_info().k[0] == 615.0
    assert rs.log.filters[1].options == {"alpha": 0.5, "delta": 20.0}
    cam.stop()
    assert rs.log.stopped


def test_missing_pyrealsense2_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)
    with pytest.raises(ImportError, match=r"pip install '\.\[hw\]'"):
        import_realsense()


def test_real_sdk_without_the_camera_names_the_serial():
    pytest.importorskip("pyrealsense2")
    cam = RealSenseCamera("555000111222")
    with pytest.raises(RuntimeError, match="serial 555000111222 is not connected"):
        cam.start()


def test_camera_info_from_the_sdks_own_intrinsics_object():
    rs = pytest.importorskip("pyrealsense2")
    intr = rs.intrinsics()
    intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy = 640, 480, 610, 611, 318, 242
    intr.model = rs.distortion.inverse_brown_conrady
    intr.coeffs = [0.0, 0.0, 0.0, 0.0, 0.0]
    info = convert.camera_info_from_intrinsics(intr)
    assert info.distortion_model == "plumb_bob" and info.k[2] == 318 and info.k[5] == 242
