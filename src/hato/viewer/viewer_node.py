"""Viewer node ("viewer"): the running rig, live in a browser (rerun's bundled web viewer).

Thin wiring around :class:`hato.viewer.rerun_log.RigLogger`. Every subscription is best-effort
with a history of one, so publishers never wait for the viewer and a slow viewer only skips
frames; callbacks keep the newest raw message per topic, and two timers decode and log them:
images at ``image_rate_hz``, everything else at ``state_rate_hz``. A topic nobody publishes
simply stays empty.

    python -m hato.viewer.viewer_node --ros-args -p web_port:=9090 -p image_rate_hz:=5.0
"""

from __future__ import annotations

import os
import socket
import time
import urllib.parse
from typing import Any

import rerun as rr

from hato import graph
from hato.graph import Node, ParameterDescriptor
from hato.graph import msgs as gmsgs
from hato.graph.msgs import get_message
from hato.graph.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from hato.viewer import rerun_log
from hato.viewer.rerun_log import IMAGE_KINDS, STREAMS, RigLogger

APP_ID = "hato"


def best_effort_qos() -> Any:
    """Best-effort, volatile, newest sample only, for every topic. Best-effort readers get no
    transient-local history in DDS, so the latched status topics come through their periodic
    republishing (the sim's task status at 2 Hz, the recorder's status at 1 Hz)."""
    return graph.qos.to_backend(QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                                           durability=DurabilityPolicy.VOLATILE))


def check_port_free(port: int, what: str) -> None:
    """A clear error naming the port when it cannot be bound (rerun itself only logs it)."""
    if not 0 < port < 65536:
        raise ValueError(f"{what} port must be within 1..65535, got {port}")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("0.0.0.0", port))
        except OSError as e:
            raise RuntimeError(f"cannot serve the {what} on port {port}: {e.strerror} (pick "
                               "another: hato view --port/--grpc-port, hato up --view-port/"
                               "--view-grpc-port, or -p web_port:=/grpc_port:=)") from None


def viewer_url(web_port: int, grpc_uri: str) -> str:
    """The page to open: the web viewer, told where the data comes from."""
    return f"http://localhost:{web_port}/?url={urllib.parse.quote(grpc_uri, safe='')}"


def serve(rec: rr.RecordingStream, web_port: int, grpc_port: int,
          memory_limit: str = "1GiB", time_panel: bool = False) -> str:
    """Start rerun's gRPC server and web viewer for ``rec``; the URL to open."""
    check_port_free(web_port, "web viewer")
    check_port_free(grpc_port, "grpc server")
    uri = rec.serve_grpc(grpc_port=grpc_port, server_memory_limit=memory_limit,
                         default_blueprint=rerun_log.blueprint(time_panel))
    rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=uri)
    return viewer_url(web_port, uri)


class ViewerNode(Node):
    def __init__(self, own_process: bool = False, **kwargs: Any) -> None:
        super().__init__("viewer", **kwargs)
        p = self._declare
        web_port = int(p("web_port", 9090, "HTTP port of the web viewer page"))
        grpc_port = int(p("grpc_port", 9876, "port of rerun's gRPC data server"))
        image_hz = float(p("image_rate_hz", 5.0, "camera frames drawn per second and stream"))
        state_hz = float(p("state_rate_hz", 20.0, "joint, touch, pose and status updates per "
                                                  "second and topic"))
        scale = float(p("image_scale", 0.5, "camera frames are shrunk by this factor"))
        quality = int(p("jpeg_quality", 0, "JPEG quality of the colour frames sent to the page "
                                           "(0: raw frames, the cheapest to draw)"))
        memory = str(p("memory_limit", "512MiB", "data the server keeps for pages that connect "
                                                   "late (the oldest goes first)"))
        save_path = str(p("save_path", "", "write an .rrd file instead of serving the page"))
        nice = int(p("nice", 10, "nice increment of the viewer's own process (0: none), so "
                                 "the rig's nodes keep priority"))
        for name, hz in (("image_rate_hz", image_hz), ("state_rate_hz", state_hz)):
            if not hz > 0:
                raise ValueError(f"parameter {name} must be positive, got {hz}")
        if nice > 0 and own_process:
            os.nice(nice)
        self.rec = rr.RecordingStream(APP_ID, recording_id=f"live-{time.time_ns()}")
        self.logger_rr = RigLogger(self.rec, image_scale=scale, jpeg_quality=quality)
        if save_path:
            self.rec.save(save_path, default_blueprint=rerun_log.blueprint())
            self.url = ""
        else:
            self.url = serve(self.rec, web_port, grpc_port, memory)
        self.logger_rr.log_static()
        self._types = {t: rerun_log.stream_type(t) for t in STREAMS}
        self._latest: dict[str, tuple[bytes, int]] = {}
        self.errors: dict[str, int] = {}
        self._subs = [self.create_subscription(get_message(self._types[t]), t, self._keep(t),
                                               best_effort_qos(), raw=True) for t in STREAMS]
        images = [t for t in STREAMS if STREAMS[t][0] in IMAGE_KINDS]
        states = [t for t in STREAMS if STREAMS[t][0] not in IMAGE_KINDS]
        self.create_timer(1.0 / image_hz, lambda: self._flush(images))
        self.create_timer(1.0 / state_hz, lambda: self._flush(states))
        where = f"writing {save_path}" if save_path else f"open {self.url}"
        self.get_logger().info(f"viewer on {len(STREAMS)} topics (best effort): {where}")
        if self.url:
            print(f"hato view: open {self.url}", flush=True)

    def _declare(self, name: str, default: Any, description: str) -> Any:
        self.declare_parameter(name, default, ParameterDescriptor(description=description))
        return self.get_parameter(name).value

    def _keep(self, topic: str) -> Any:
        latest = self._latest

        def cb(data: bytes) -> None:
            latest[topic] = (data, time.time_ns())

        return cb

    def _flush(self, names: list[str]) -> None:
        ts = gmsgs.typestore()
        for topic in names:
            item = self._latest.pop(topic, None)
            if item is None:
                continue
            data, t_ns = item
            try:
                self.logger_rr.log(topic, gmsgs.decode_cdr(data, self._types[topic], ts), t_ns)
            except Exception as e:  # noqa: BLE001 - one bad message must not stop the view
                self.errors[topic] = self.errors.get(topic, 0) + 1
                self.get_logger().warn(f"not drawn: a message on {topic} ({e})",
                                       throttle_duration_sec=5.0)

    def close(self) -> None:
        self.rec.flush()


def viewer_process() -> ViewerNode:
    """The node as the only one in its process (which it may renice)."""
    return ViewerNode(own_process=True)


def main(args: list[str] | None = None) -> int:
    return graph.run_node(viewer_process, args)


if __name__ == "__main__":
    raise SystemExit(main())
