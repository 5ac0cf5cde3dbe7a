"""Recorder node ("recorder"): every recorded topic into one rosbag2 per episode.

Thin wiring around :class:`hato.recording.recorder.Recorder`: raw (CDR) subscriptions whose
callbacks only enqueue bytes, controller buttons and ``/recorder/command`` for episode control,
``/sim/task_status`` for metadata, and a latched ``/recorder/status``.

    python -m hato.recording.recorder_node --ros-args -p output_dir:=episodes \
        -p storage:=mcap -p compress_images:=jpeg -p operator:=alice
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from hato import graph, topics
from hato.graph import Node, ParameterDescriptor
from hato.graph import msgs as gmsgs
from hato.graph.convert import now_ns, ns_to_stamp
from hato.graph.msgs import get_message
from hato.recording.recorder import BUTTONS, Recorder
from hato.recording.writer import COMPRESSIONS, STORAGES, RecordedTopic

BUTTON_FIELDS = {"primary": "primary_button", "secondary": "secondary_button",
                 "thumbstick_pressed": "thumbstick_pressed", "trigger_pressed": "trigger_pressed",
                 "grip_pressed": "grip_pressed"}
assert set(BUTTON_FIELDS) == set(BUTTONS)
READER_DEPTH = 50


def parse_topics(text: str) -> list[RecordedTopic]:
    """``""`` -> the topic table's recorded rows; else ``"name[:pkg/msg/Type], ..."``."""
    if not text.strip():
        return [RecordedTopic(t, topics.spec(t).type, topics.spec(t).qos)
                for t in topics.recorded_topics()]
    out: list[RecordedTopic] = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        name, _, mtype = part.partition(":")
        name = name.strip()
        if not name.startswith("/"):
            raise ValueError(f"topics: {name!r} is not an absolute topic name")
        if mtype:
            qos = topics.BY_NAME[name].qos if name in topics.BY_NAME else "state"
            out.append(RecordedTopic(name, gmsgs.normalize_type_name(mtype.strip()), qos))
        elif name in topics.BY_NAME:
            out.append(RecordedTopic(name, topics.spec(name).type, topics.spec(name).qos))
        else:
            raise ValueError(f"topics: {name!r} is not in the topic table; give its type as "
                             f"'{name}:pkg/msg/Type'")
    if len({t.name for t in out}) != len(out):
        raise ValueError("topics: a topic is listed twice")
    return out


class _LogBridge(logging.Handler):
    """Core log records (hato.recording.*) go to the node's logger."""

    def __init__(self, node: Node) -> None:
        super().__init__(logging.INFO)
        self.node = node

    def emit(self, record: logging.LogRecord) -> None:
        log = self.node.get_logger()
        text = record.getMessage()
        if record.levelno >= logging.ERROR:
            log.error(text)
        elif record.levelno >= logging.WARNING:
            log.warn(text)
        else:
            log.info(text)


class RecorderNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("recorder", **kwargs)
        p = self._declare
        output_dir = p("output_dir", "episodes", "directory receiving one bag per episode")
        storage = p("storage", "mcap", f"bag storage: {' | '.join(STORAGES)}")
        compress = p("compress_images", "none",
                     "none | jpeg | png: colour as JPEG/PNG, depth as PNG, sensor_msgs/"
                     "CompressedImage on '<topic>/compressed'")
        jpeg_quality = p("jpeg_quality", 90, "JPEG quality 1..100 when compress_images:=jpeg")
        queue_size = p("queue_size", 20000, "messages the write queue holds before dropping")
        queue_mb = p("queue_mb", 1024.0, "bytes (MiB) the write queue holds before dropping")
        flush = p("flush_interval", 1.0, "seconds between flushes (what a crash can lose)")
        workers = p("compress_workers", 2, "threads compressing images")
        nice = p("writer_nice", 10, "nice increment of the writer/encoder threads (0: none), so "
                                    "message reception keeps priority")
        operator = p("operator", "", "operator name stored with every episode")
        topic_text = p("topics", "", "comma-separated topics (name or name:pkg/msg/Type); "
                                     "empty = the topic table's recorded topics")
        buttons = p("buttons", "start_stop:right.primary,discard:right.secondary",
                    "controller bindings 'action:side.button' (actions start, stop, start_stop, "
                    "discard; buttons " + ", ".join(BUTTONS) + "); empty disables")
        status_hz = p("status_rate_hz", 1.0, "status publishing rate")
        if storage not in STORAGES:
            raise ValueError(f"parameter storage must be one of {sorted(STORAGES)}, "
                             f"got {storage!r}")
        if compress not in COMPRESSIONS:
            raise ValueError(f"parameter compress_images must be one of {COMPRESSIONS}, "
                             f"got {compress!r}")
        if not status_hz > 0:
            raise ValueError("parameter status_rate_hz must be positive")
        self.recorded = parse_topics(topic_text)
        for t in self.recorded:
            get_message(t.msgtype)  # a clear error for an unknown type, before recording
        self.core = Recorder(
            Path(output_dir).expanduser(),
            self.recorded,
            {"storage": storage, "compress_images": compress, "jpeg_quality": int(jpeg_quality),
             "queue_size": int(queue_size), "queue_mb": float(queue_mb),
             "flush_interval_s": float(flush), "compress_workers": int(workers),
             "writer_nice": int(nice)},
            operator=operator,
            button_map=buttons,
            clock_ns=lambda: now_ns(self),
            typestore=gmsgs.typestore(),
            on_change=self.publish_status,
            background_close=True,
        )
        self._bridge = _LogBridge(self)
        core_log = logging.getLogger("hato.recording")
        core_log.addHandler(self._bridge)
        core_log.setLevel(logging.INFO)
        core_log.propagate = False
        self._status_type = get_message("hato_msgs/msg/RecorderStatus")
        self.status_pub = self.create_publisher(self._status_type, topics.RECORDER_STATUS,
                                                graph.topic_qos(topics.RECORDER_STATUS))
        self._subs = []
        recorded_names = {t.name for t in self.recorded}
        control = {topics.quest_input(s): s for s in ("left", "right")}
        for t in self.recorded:
            self._subs.append(self.create_subscription(
                get_message(t.msgtype), t.name,
                self._make_cb(t.name, control.get(t.name), t.msgtype), self._qos(t), raw=True))
        for name, side in control.items():
            if name not in recorded_names:
                self._subs.append(self.create_subscription(
                    get_message(topics.spec(name).type), name, self._make_cb(None, side),
                    graph.topic_qos(name), raw=True))
        self._task_is_recorded = topics.SIM_TASK_STATUS in recorded_names
        if not self._task_is_recorded:
            self._subs.append(self.create_subscription(
                get_message(topics.spec(topics.SIM_TASK_STATUS).type), topics.SIM_TASK_STATUS,
                self._make_cb(None, None, task=True), graph.topic_qos(topics.SIM_TASK_STATUS),
                raw=True))
        self.create_subscription(get_message("std_msgs/msg/String"), topics.RECORDER_COMMAND,
                                 self._on_command, graph.topic_qos(topics.RECORDER_COMMAND))
        self.create_timer(1.0 / float(status_hz), self.publish_status)
        self.get_logger().info(
            f"recorder ready: {len(self.recorded)} topics -> {self.core.output_dir} "
            f"({storage}, images {compress}); buttons '{buttons}'")
        self.publish_status()

    def _declare(self, name: str, default: Any, description: str) -> Any:
        self.declare_parameter(name, default, ParameterDescriptor(description=description))
        return self.get_parameter(name).value

    @staticmethod
    def _qos(t: RecordedTopic) -> Any:
        """The table's profile with a deeper reader history, so a burst waits in DDS instead of
        being overwritten before the executor takes it (the write queue counts real drops)."""
        base = graph.qos.profile(t.qos)
        return graph.QoSProfile(depth=max(int(base.depth), READER_DEPTH),
                                reliability=base.reliability, durability=base.durability)

    def _make_cb(self, record_as: str | None, side: str | None, msgtype: str = "",
                 task: bool = False) -> Any:
        core = self.core
        task = task or record_as == topics.SIM_TASK_STATUS
        ts = gmsgs.typestore()

        def cb(data: bytes) -> None:
            # cut to the message's length: Fast DDS's serialized messages carry trailing slack
            if record_as is not None:
                core.on_message(record_as, gmsgs.exact_cdr(data, msgtype), now_ns(self))
            try:
                if side is not None:
                    msg = gmsgs.decode_cdr(data, "hato_msgs/msg/ControllerInput", ts)
                    core.on_controller(side, {b: bool(getattr(msg, f))
                                              for b, f in BUTTON_FIELDS.items()})
                elif task:
                    msg = gmsgs.decode_cdr(data, "hato_msgs/msg/TaskStatus", ts)
                    core.on_task_status({"task": msg.task, "seed": int(msg.seed),
                                         "init": msg.init, "episode": int(msg.episode),
                                         "pickup": bool(msg.pickup),
                                         "success": bool(msg.success)})
            except Exception as e:  # noqa: BLE001 - a malformed control message is reported
                self.get_logger().error(f"bad control message ({e})", throttle_duration_sec=1.0)

        return cb

    def _on_command(self, msg: Any) -> None:
        try:
            self.core.on_command(str(msg.data))
        except ValueError as e:
            self.core.last_error = str(e)
            self.get_logger().error(f"recorder command {msg.data!r}: {e}")
            self.publish_status()

    def publish_status(self) -> None:
        st = self.core.status()
        msg = self._status_type()
        msg.header.stamp = ns_to_stamp(now_ns(self))
        msg.recording = st["recording"]
        msg.episode = st["episode"]
        msg.path = st["path"]
        msg.episodes_saved = st["episodes_saved"]
        msg.episodes_discarded = st["episodes_discarded"]
        msg.messages = st["messages"]
        msg.drops = st["drops"]
        msg.last_error = st["last_error"]
        self.status_pub.publish(msg)

    def close(self) -> None:
        """Called on shutdown: an open episode is saved rather than lost."""
        self.core.close()
        logging.getLogger("hato.recording").removeHandler(self._bridge)


def main(args: list[str] | None = None) -> int:
    return graph.run_node(RecorderNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
