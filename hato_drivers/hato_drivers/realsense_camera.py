"""realsense_camera: one RealSense RGB-D camera, chosen by serial number.

Run: ``python -m hato_drivers.realsense_camera --ros-args -p camera:=head -p serial:=123456789012
-r __node:=head_realsense_camera``. Publishes colour (rgb8), depth aligned to colour (16UC1, mm)
and the colour CameraInfo for every frame; optionally a JPEG CompressedImage of the colour.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hato import graph, rig, topics
from hato.graph import Node, ParameterDescriptor, convert
from hato.graph.msgs import get_message
from hato_drivers.interfaces import camera_topics
from hato_drivers.realsense import convert as rsconv
from hato_drivers.realsense.device import FilterOptions, RealSenseCamera


def _param(node: Node, name: str, default: Any, text: str) -> Any:
    return node.declare_parameter(name, default, ParameterDescriptor(description=text)).value


class RealSenseCameraNode(Node):
    def __init__(self, *, rs: Any = None, **kwargs: Any) -> None:
        """``rs`` replaces the pyrealsense2 module (tests); otherwise it is imported (hardware)."""
        super().__init__(kwargs.pop("node_name", "realsense_camera"), **kwargs)
        camera = _param(self, "camera", "head", f"which rig camera: one of {rig.CAMERAS}")
        if camera not in rig.CAMERAS:
            raise ValueError(f"camera must be one of {rig.CAMERAS}, got {camera!r}")
        self.camera_name = camera
        serial = str(_param(self, "serial", "", "the camera's serial number"))
        width = int(_param(self, "width", rig.CAMERA_WIDTH, "stream width (px)"))
        height = int(_param(self, "height", rig.CAMERA_HEIGHT, "stream height (px)"))
        fps = int(_param(self, "fps", 30, "stream rate (frames per second)"))
        self.publish_compressed = bool(_param(self, "publish_compressed", False,
                                              "also publish JPEG colour on .../compressed"))
        self.jpeg_quality = int(_param(self, "jpeg_quality", 90, "JPEG quality 1..100"))
        filters = str(_param(self, "filters", "",
                             "depth filters, comma separated: threshold, spatial, temporal, "
                             "hole_filling (applied in that order)"))
        d = FilterOptions()
        options = FilterOptions(
            min_distance_m=float(_param(self, "depth_min", d.min_distance_m,
                                        "threshold filter: nearest valid depth (m)")),
            max_distance_m=float(_param(self, "depth_max", d.max_distance_m,
                                        "threshold filter: farthest valid depth (m)")),
            spatial_alpha=float(_param(self, "spatial_alpha", d.spatial_alpha,
                                       "spatial filter smoothing alpha")),
            spatial_delta=float(_param(self, "spatial_delta", d.spatial_delta,
                                       "spatial filter step-size delta")),
            temporal_alpha=float(_param(self, "temporal_alpha", d.temporal_alpha,
                                        "temporal filter smoothing alpha")),
            temporal_delta=float(_param(self, "temporal_delta", d.temporal_delta,
                                        "temporal filter step-size delta")),
            hole_filling_mode=int(_param(self, "hole_filling_mode", d.hole_filling_mode,
                                         "0 fill from left, 1 farthest around, 2 nearest "
                                         "around")),
        )
        self.frame_id = (_param(self, "frame_id", "", "frame of the images; default "
                                "<camera>_color_optical_frame")
                         or rsconv.camera_frame_id(camera))
        if not 1 <= self.jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality must be 1..100, got {self.jpeg_quality}")
        if fps <= 0 or not math.isfinite(fps):
            raise ValueError(f"fps must be positive, got {fps}")

        self.device = RealSenseCamera(serial, width, height, fps, filters, options, rs=rs)
        self.device.start()  # HARDWARE ONLY with the real SDK; fails naming a missing serial
        self.info = self.device.camera_info()

        io = camera_topics(camera)
        Image = get_message(topics.spec(io.publishes[0]).type)  # noqa: N806
        CameraInfo = get_message(topics.spec(io.publishes[2]).type)  # noqa: N806
        self._info_type = CameraInfo
        self.pub_color = self.create_publisher(Image, io.publishes[0],
                                               graph.topic_qos(io.publishes[0]))
        self.pub_depth = self.create_publisher(Image, io.publishes[1],
                                               graph.topic_qos(io.publishes[1]))
        self.pub_info = self.create_publisher(CameraInfo, io.publishes[2],
                                              graph.topic_qos(io.publishes[2]))
        self.pub_compressed = None
        if self.publish_compressed:
            name = topics.camera_color_compressed(camera)
            # not a row of the topic table (it has no sim counterpart): camera-frame QoS
            self._compressed_type = get_message("sensor_msgs/msg/CompressedImage")
            self.pub_compressed = self.create_publisher(self._compressed_type, name,
                                                        graph.qos.profile("sensor"))
        self.failures = 0
        self.frames = 0
        self.timer = self.create_timer(1.0 / fps, self.tick)
        self.get_logger().info(
            f"{camera} camera {serial}: {width}x{height} @ {fps} fps, depth aligned to colour, "
            f"filters {self.device.filters or 'none'}")

    def tick(self) -> None:
        try:
            frame = self.device.read(timeout_ms=1000)
        except RuntimeError as e:
            self.failures += 1
            self.get_logger().warning(f"{self.camera_name} camera: {e}", throttle_duration_sec=2.0)
            return
        self.failures = 0
        self.frames += 1
        stamp = self.get_clock().now().to_msg()
        self.pub_color.publish(convert.numpy_to_image(frame.color, rsconv.COLOR_ENCODING,
                                                      stamp, self.frame_id))
        self.pub_depth.publish(convert.numpy_to_image(frame.depth_mm, rsconv.DEPTH_ENCODING,
                                                      stamp, self.frame_id))
        self.pub_info.publish(rsconv.fill_camera_info(self._info_type(), self.info, stamp,
                                                      self.frame_id))
        if self.pub_compressed is not None:
            fmt, data = rsconv.compress_color_jpeg(frame.color, self.jpeg_quality)
            msg = self._compressed_type()
            msg.header.stamp = stamp
            msg.header.frame_id = self.frame_id
            msg.format = fmt
            msg.data = np.frombuffer(data, np.uint8) if hasattr(msg.data, "dtype") else data
            self.pub_compressed.publish(msg)

    def close(self) -> None:
        self.device.stop()

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return graph.run_node(RealSenseCameraNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
