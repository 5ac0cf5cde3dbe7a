"""Decoded rig messages into a rerun recording: one place that knows the entity paths, used by
the live viewer node and by the bag viewer alike.

Messages arrive decoded (rosbags-style objects, as the typestore's ``deserialize_cdr`` gives
them); nothing here touches the graph.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from hato import rig, topics
from hato.data.bags import decode_image
from hato.viewer import core

TIMELINE = "time"
DEPTH_RANGE_MM = (0.0, 2000.0)


def _stream_table() -> dict[str, tuple[str, str]]:
    """topic -> (kind, key) for every topic the view draws."""
    out: dict[str, tuple[str, str]] = {}
    for cam in rig.CAMERAS:
        out[topics.camera_color(cam)] = ("color", cam)
        out[topics.camera_color_compressed(cam)] = ("color", cam)
        out[topics.camera_depth(cam)] = ("depth", cam)
        out[topics.camera_depth(cam) + "/compressed"] = ("depth", cam)
    for s in rig.SIDES:
        out[topics.hand_touch(s)] = ("touch", s)
        out[topics.arm_joint_states(s)] = ("joints_measured", f"{s}_arm")
        out[topics.arm_joint_command(s)] = ("joints_commanded", f"{s}_arm")
        out[topics.hand_joint_states(s)] = ("joints_measured", f"{s}_hand")
        out[topics.hand_joint_command(s)] = ("joints_commanded", f"{s}_hand")
        out[topics.quest_input(s)] = ("quest", s)
        out[topics.arm_eef_pose(s)] = ("eef", s)
    out[topics.SIM_OBJECTS] = ("objects", "")
    out[topics.SIM_TASK_STATUS] = ("task", "")
    out[topics.RECORDER_STATUS] = ("recorder", "")
    out[topics.POLICY_ACTION_CHUNK] = ("chunk", "")
    return out


STREAMS: dict[str, tuple[str, str]] = _stream_table()
IMAGE_KINDS = ("color", "depth")


def stream_type(topic: str) -> str:
    """The ROS type of a viewed topic (compressed images are sensor_msgs/CompressedImage)."""
    if topic.endswith("/compressed"):
        return "sensor_msgs/msg/CompressedImage"
    return topics.spec(topic).type


def _joint_names(limb: str) -> list[str]:
    side, part = limb.split("_")
    return rig.arm_joint_names(side) if part == "arm" else rig.hand_joint_names(side)


def default_fk(side: str, q: np.ndarray) -> np.ndarray:
    """Flange pose in the arm base frame, from the shared kinematic model."""
    from hato.robot.model import arm_model

    return arm_model(side).fk(q)


def blueprint(time_panel: bool = False) -> rrb.Blueprint:
    """Cameras on the left (colour over depth, touch below), the 3-D scene and plots right; the
    time panel (the slider) open for recordings, folded for the live view."""
    color = [rrb.Spatial2DView(origin=f"cameras/{c}/color", name=f"{c} colour")
             for c in rig.CAMERAS]
    depth = [rrb.Spatial2DView(origin=f"cameras/{c}/depth", name=f"{c} depth")
             for c in rig.CAMERAS]
    touch = [rrb.Spatial2DView(origin=f"touch/{s}", name=f"{s} touch") for s in rig.SIDES]
    joints = [rrb.TimeSeriesView(origin=f"joints/{s}_{part}", name=f"{s} {part}: measured vs "
                                 "commanded") for part in ("arm", "hand") for s in rig.SIDES]
    left = rrb.Vertical(rrb.Horizontal(*color), rrb.Horizontal(*depth), rrb.Horizontal(*touch),
                        row_shares=[3, 3, 2])
    right = rrb.Vertical(
        rrb.Horizontal(rrb.Spatial3DView(origin="world", name="EEF, objects, policy chunk"),
                       rrb.TextDocumentView(origin="status", name="task and recorder"),
                       column_shares=[3, 1]),
        rrb.Tabs(*joints),
        rrb.Horizontal(rrb.TimeSeriesView(origin="touch_sum", name="touch sums"),
                       rrb.TimeSeriesView(origin="quest", name="Quest trigger / grip"),
                       rrb.TimeSeriesView(origin="state", name="task / recorder")),
        row_shares=[4, 3, 3])
    return rrb.Blueprint(rrb.Horizontal(left, right, column_shares=[3, 2]),
                         rrb.TimePanel(state="expanded" if time_panel else "collapsed"),
                         rrb.BlueprintPanel(state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"))


class RigLogger:
    """Logs decoded rig messages to one rerun recording stream."""

    def __init__(self, rec: rr.RecordingStream, image_scale: float = 0.5, jpeg_quality: int = 0,
                 fk: Callable[[str, np.ndarray], np.ndarray] | None = None) -> None:
        if not 0.05 <= image_scale <= 1.0:
            raise ValueError(f"image_scale must be within 0.05..1, got {image_scale}")
        if not 0 <= jpeg_quality <= 100:
            raise ValueError(f"jpeg_quality must be within 0 (raw frames)..100, got {jpeg_quality}")
        self.rec = rec
        self.image_scale = float(image_scale)
        self.jpeg_quality = int(jpeg_quality)
        self.fk = fk or default_fk
        self._task: dict[str, Any] = {}
        self._recorder: dict[str, Any] = {}
        self.logged: dict[str, int] = {}

    def log_static(self) -> None:
        """The world frame and the arm bases (static: every time point sees them)."""
        rec = self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for side in rig.SIDES:
            xyz, yaw = core.arm_base_transform(side)
            rec.log(f"world/{side}_base", rr.Transform3D(
                translation=xyz, rotation_axis_angle=rr.RotationAxisAngle(axis=(0, 0, 1),
                                                                          radians=yaw)),
                    rr.TransformAxes3D(0.1), static=True)

    def log(self, topic: str, msg: Any, t_ns: int) -> None:
        """Draw one message of a viewed topic at time ``t_ns`` (ns since the epoch)."""
        kind, key = STREAMS[topic]
        self.rec.set_time(TIMELINE, timestamp=t_ns * 1e-9)
        getattr(self, f"_log_{kind}")(key, msg, stream_type(topic))
        self.logged[topic] = self.logged.get(topic, 0) + 1

    # --- per kind ---------------------------------------------------------------------------
    def _scaled(self, img: np.ndarray, interpolation: int) -> np.ndarray:
        if self.image_scale >= 1.0:
            return img
        import cv2

        h, w = img.shape[:2]
        size = (max(1, round(w * self.image_scale)), max(1, round(h * self.image_scale)))
        return cv2.resize(img, size, interpolation=interpolation)

    def _log_color(self, cam: str, msg: Any, msgtype: str) -> None:
        import cv2

        img = self._scaled(decode_image(msg, msgtype), cv2.INTER_AREA)
        if img.ndim == 2:
            img = np.repeat(img[:, :, None], 3, axis=2)
        image = rr.Image(img, color_model="RGB")
        if self.jpeg_quality:
            image = image.compress(jpeg_quality=self.jpeg_quality)
        self.rec.log(f"cameras/{cam}/color", image)

    def _log_depth(self, cam: str, msg: Any, msgtype: str) -> None:
        import cv2

        depth = self._scaled(decode_image(msg, msgtype), cv2.INTER_NEAREST)
        self.rec.log(f"cameras/{cam}/depth", rr.DepthImage(
            depth, meter=1000.0, colormap="turbo", depth_range=DEPTH_RANGE_MM))

    def _log_touch(self, side: str, msg: Any, _msgtype: str) -> None:
        values = np.asarray(msg.values, dtype=float)
        heat = core.touch_heatmap(values, side, int(msg.sensors_per_finger))
        self.rec.log(f"touch/{side}/heatmap", rr.Image(core.colorize(heat), color_model="RGB"))
        for name, total in core.touch_sums(values).items():
            self.rec.log(f"touch_sum/{side}/{name}", rr.Scalars(total))

    def _log_joints(self, limb: str, msg: Any, which: str) -> None:
        series = core.joint_series(list(msg.name), np.asarray(msg.position), _joint_names(limb))
        for joint, value in series.items():
            self.rec.log(f"joints/{limb}/{joint}/{which}", rr.Scalars(value))

    def _log_joints_measured(self, limb: str, msg: Any, _msgtype: str) -> None:
        self._log_joints(limb, msg, "measured")

    def _log_joints_commanded(self, limb: str, msg: Any, _msgtype: str) -> None:
        self._log_joints(limb, msg, "commanded")

    def _log_quest(self, side: str, msg: Any, _msgtype: str) -> None:
        self.rec.log(f"quest/{side}/trigger", rr.Scalars(float(msg.trigger)))
        self.rec.log(f"quest/{side}/grip", rr.Scalars(float(msg.grip)))

    def _log_eef(self, side: str, msg: Any, _msgtype: str) -> None:
        p, q = msg.pose.position, msg.pose.orientation
        xyz = np.array([p.x, p.y, p.z], dtype=float)
        xyzw = np.array([q.x, q.y, q.z, q.w], dtype=float)
        if not (np.all(np.isfinite(xyz)) and np.all(np.isfinite(xyzw))
                and np.linalg.norm(xyzw) > 1e-9):
            raise ValueError(f"{side} EEF pose is not finite or has a zero quaternion")
        self.rec.log(f"world/{side}_base/eef", rr.Transform3D(
            translation=xyz, quaternion=rr.Quaternion(xyzw=xyzw / np.linalg.norm(xyzw))),
            rr.TransformAxes3D(0.08))

    def _log_objects(self, _key: str, msg: Any, _msgtype: str) -> None:
        names, points = [], []
        for tf in msg.transforms:
            t = tf.transform.translation
            xyz = [float(t.x), float(t.y), float(t.z)]
            if np.all(np.isfinite(xyz)):
                names.append(str(tf.child_frame_id))
                points.append(xyz)
        self.rec.log("world/objects", rr.Points3D(np.reshape(points, (-1, 3)), labels=names,
                                                  radii=0.02, colors=(60, 160, 255)))

    def _log_chunk(self, _key: str, msg: Any, _msgtype: str) -> None:
        traj = core.chunk_to_trajectory(msg.data, int(msg.horizon), int(msg.action_dim),
                                        int(msg.start_step), self.fk, float(msg.inference_time))
        for side in rig.SIDES:
            pts = traj.arm_positions[side]
            base = f"world/{side}_base/policy_chunk"
            self.rec.log(base, rr.LineStrips3D([pts], colors=(255, 170, 0), radii=0.004))
            self.rec.log(f"{base}/steps", rr.Points3D(pts, radii=0.007, colors=(255, 120, 0)))
        self.rec.log("state/policy/inference_time_s", rr.Scalars(traj.inference_time))

    def _log_task(self, _key: str, msg: Any, _msgtype: str) -> None:
        self._task = {"task": msg.task, "seed": int(msg.seed), "episode": int(msg.episode),
                      "pickup": bool(msg.pickup), "success": bool(msg.success),
                      "elapsed": float(msg.elapsed)}
        self.rec.log("state/task/pickup", rr.Scalars(float(msg.pickup)))
        self.rec.log("state/task/success", rr.Scalars(float(msg.success)))
        self._log_status_text()

    def _log_recorder(self, _key: str, msg: Any, _msgtype: str) -> None:
        self._recorder = {"recording": bool(msg.recording), "episode": str(msg.episode),
                          "saved": int(msg.episodes_saved),
                          "discarded": int(msg.episodes_discarded), "drops": int(msg.drops),
                          "error": str(msg.last_error)}
        self.rec.log("state/recorder/recording", rr.Scalars(float(msg.recording)))
        self.rec.log("state/recorder/drops", rr.Scalars(float(msg.drops)))
        self._log_status_text()

    def _log_status_text(self) -> None:
        self.rec.log("status", rr.TextDocument(status_markdown(self._task, self._recorder),
                                               media_type=rr.MediaType.MARKDOWN))


def status_markdown(task: dict[str, Any], recorder: dict[str, Any]) -> str:
    """The task and recorder panel."""
    lines = ["### Task"]
    if task:
        lines += [f"**{task['task']}** seed {task['seed']}, episode {task['episode']}, "
                  f"{task['elapsed']:.1f} s",
                  f"- pickup: {'yes' if task['pickup'] else 'no'}",
                  f"- success: {'yes' if task['success'] else 'no'}"]
    else:
        lines.append("no /sim/task_status yet")
    lines.append("### Recorder")
    if recorder:
        state = (f"**recording** {recorder['episode']}" if recorder["recording"] else "idle")
        lines += [f"- {state}",
                  f"- saved {recorder['saved']}, discarded {recorder['discarded']}, "
                  f"drops {recorder['drops']}"]
        if recorder["error"]:
            lines.append(f"- last error: {recorder['error']}")
    else:
        lines.append("no /recorder/status yet")
    return "\n".join(lines)
