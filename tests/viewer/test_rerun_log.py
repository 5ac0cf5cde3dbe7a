"""What the view logs for each kind of message (a recording stand-in records the calls), and
recorded bags into .rrd files."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import rerun as rr

from hato import rig, topics
from hato.data import synthetic
from hato.graph import msgs as gmsgs
from hato.viewer import rerun_log
from hato.viewer.bag import log_bag
from hato.viewer.rerun_log import RigLogger


class FakeRec:
    def __init__(self) -> None:
        self.logged: list[tuple[float | None, str, tuple]] = []
        self.t: float | None = None

    def set_time(self, timeline: str, *, timestamp: float) -> None:
        assert timeline == rerun_log.TIMELINE
        self.t = timestamp

    def log(self, path: str, *archetypes, static: bool = False) -> None:
        self.logged.append((None if static else self.t, path, archetypes))

    def paths(self) -> dict[str, tuple]:
        return {p: a for _t, p, a in self.logged}


@pytest.fixture
def ts():
    return gmsgs.typestore()


def _t(ts, name):
    return ts.types[name]


def test_every_stream_is_in_the_topic_table():
    for t in rerun_log.STREAMS:
        base = t.removesuffix("/compressed")
        assert base in topics.BY_NAME, t
    assert topics.POLICY_ACTION_CHUNK in rerun_log.STREAMS
    assert rerun_log.stream_type(topics.POLICY_ACTION_CHUNK) == "hato_msgs/msg/ActionChunk"


def test_joints_touch_quest_and_images(ts):
    rec = FakeRec()
    log = RigLogger(rec, image_scale=0.5)
    T = ts.types
    hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                   frame_id="")
    names = rig.arm_joint_names("right")
    js = T["sensor_msgs/msg/JointState"](header=hdr, name=names, position=np.arange(6.0),
                                         velocity=np.zeros(0), effort=np.zeros(0))
    log.log(topics.arm_joint_states("right"), js, 2_000_000_000)
    log.log(topics.arm_joint_command("right"), js, 2_000_000_000)
    p = rec.paths()
    assert "joints/right_arm/elbow/measured" in p and "joints/right_arm/elbow/commanded" in p
    assert rec.logged[-1][0] == pytest.approx(2.0)

    touch = T["hato_msgs/msg/TouchArray"](header=hdr, finger_names=list(rig.FINGERS),
                                          sensors_per_finger=6,
                                          values=np.full(30, 300, dtype=np.uint16))
    log.log(topics.hand_touch("left"), touch, 3_000_000_000)
    (img,) = rec.paths()["touch/left/heatmap"]
    assert isinstance(img, rr.Image)
    assert "touch_sum/left/hand" in rec.paths()

    quest = T["hato_msgs/msg/ControllerInput"](header=hdr, trigger=0.75, grip=0.25,
                                               thumbstick=np.zeros(2, np.float32),
                                               primary_button=False, secondary_button=False,
                                               thumbstick_pressed=False, thumb_rest_touched=False,
                                               trigger_pressed=True, grip_pressed=False)
    log.log(topics.quest_input("left"), quest, 3_000_000_000)
    assert "quest/left/trigger" in rec.paths() and "quest/left/grip" in rec.paths()

    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[:, :32] = 200
    im = T["sensor_msgs/msg/Image"](header=hdr, height=48, width=64, encoding="rgb8",
                                    is_bigendian=0, step=64 * 3, data=rgb.ravel())
    log.log(topics.camera_color("head"), im, 4_000_000_000)
    (colour,) = rec.paths()["cameras/head/color"]
    assert isinstance(colour, rr.Image)
    depth = T["sensor_msgs/msg/Image"](header=hdr, height=48, width=64, encoding="16UC1",
                                       is_bigendian=0, step=128,
                                       data=np.full(48 * 64, 700, "<u2").view(np.uint8))
    log.log(topics.camera_depth("head"), depth, 4_000_000_000)
    (d,) = rec.paths()["cameras/head/depth"]
    assert isinstance(d, rr.DepthImage)
    assert log.logged[topics.camera_color("head")] == 1


def _chunk(ts, horizon=8, start=40):
    T = ts.types
    actions = np.zeros((horizon, rig.ACTION_DIM), np.float32)
    sl = rig.action_slices()
    for s in rig.SIDES:
        actions[:, sl[f"{s}_arm"]] = rig.arm_reset_rad(s)
    actions[:, sl["left_arm"].start] += np.linspace(0, 0.3, horizon)  # pan sweeps
    hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                   frame_id="")
    return T["hato_msgs/msg/ActionChunk"](header=hdr, start_step=start, horizon=horizon,
                                          action_dim=rig.ACTION_DIM, names=[],
                                          data=actions.ravel(), inference_time=0.12,
                                          prefix_length=0)


def test_policy_chunk_as_future_trajectory(ts):
    rec = FakeRec()
    log = RigLogger(rec)
    log.log(topics.POLICY_ACTION_CHUNK, _chunk(ts), 5_000_000_000)
    p = rec.paths()
    (strip,) = p["world/left_base/policy_chunk"]
    assert isinstance(strip, rr.LineStrips3D)
    (steps,) = p["world/left_base/policy_chunk/steps"]
    pts = np.array(steps.positions.pa_array.to_pylist())
    assert pts.shape == (8, 3)
    # The pan sweep moves the flange: the future path is not a single point.
    assert np.linalg.norm(pts[-1] - pts[0]) > 0.05
    bad = _chunk(ts)
    bad.action_dim = 20
    with pytest.raises(ValueError, match="action_dim 20"):
        log.log(topics.POLICY_ACTION_CHUNK, bad, 5_000_000_000)


def test_task_and_recorder_status_text(ts):
    rec = FakeRec()
    log = RigLogger(rec)
    T = ts.types
    hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                   frame_id="")
    log.log(topics.SIM_TASK_STATUS, T["hato_msgs/msg/TaskStatus"](
        header=hdr, task="block_stacking", seed=3, init="default", episode=2, pickup=True,
        success=False, elapsed=4.5), 1)
    log.log(topics.RECORDER_STATUS, T["hato_msgs/msg/RecorderStatus"](
        header=hdr, recording=True, episode="ep_0003", path="x", episodes_saved=2,
        episodes_discarded=1, messages=10, drops=0, last_error=""), 2)
    text = rerun_log.status_markdown(log._task, log._recorder)
    assert "block_stacking" in text and "pickup: yes" in text and "success: no" in text
    assert "**recording** ep_0003" in text and "drops 0" in text
    assert "state/recorder/recording" in rec.paths()


def test_bad_pose_is_refused(ts):
    T = ts.types
    hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                   frame_id="")
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=float("nan"), y=0.0, z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
    with pytest.raises(ValueError, match="not finite"):
        RigLogger(FakeRec()).log(topics.arm_eef_pose("left"),
                                 T["geometry_msgs/msg/PoseStamped"](header=hdr, pose=pose), 1)


def test_bag_decimates_images_and_keeps_every_state(tmp_path, ts):
    spec = synthetic.SynthSpec(duration_s=2.0, camera_hz=30.0)
    synthetic.write_episode(tmp_path / "ep", ts, spec)
    rec = FakeRec()
    result = log_bag(tmp_path / "ep", RigLogger(rec), image_rate_hz=5.0)
    color = topics.camera_color("head")
    assert 9 <= result.logged[color] <= 11  # 5 Hz of a 30 Hz stream over 2 s
    assert result.skipped[color] > 40
    assert result.logged[topics.arm_joint_states("left")] == pytest.approx(200, abs=2)
    assert not result.bad
    times = [t for t, p, _a in rec.logged if p == "cameras/head/color"]
    assert times == sorted(times) and times[0] == pytest.approx(spec.start_ns * 1e-9, abs=0.1)


def test_hato_view_bag_save_writes_an_rrd(tmp_path, ts):
    synthetic.write_episode(tmp_path / "ep", ts, synthetic.SynthSpec(duration_s=1.0))
    out = tmp_path / "ep.rrd"
    r = subprocess.run([sys.executable, "-m", "hato.cli.main", "view", "--bag",
                        str(tmp_path / "ep"), "--save", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "wrote" in r.stdout and out.stat().st_size > 10_000
    assert out.read_bytes()[:4] == b"RRF2"
    bad = subprocess.run([sys.executable, "-m", "hato.cli.main", "view", "--bag",
                          str(tmp_path / "missing"), "--save", str(out)],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "missing" in bad.stderr


def test_hato_view_bag_serves_the_page(tmp_path, ts):
    import socket
    import urllib.request

    synthetic.write_episode(tmp_path / "ep", ts, synthetic.SynthSpec(duration_s=1.0))
    ports = []
    for _ in range(2):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            ports.append(s.getsockname()[1])
    proc = subprocess.Popen([sys.executable, "-m", "hato.cli.main", "view", "--bag",
                             str(tmp_path / "ep"), "--port", str(ports[0]), "--grpc-port",
                             str(ports[1]), "--duration", "60"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        url = None
        for line in proc.stdout:  # ends when the process does
            if "open http://" in line:
                url = line.split("open ", 1)[1].split()[0]
                break
        assert url and f":{ports[0]}/" in url and str(ports[1]) in url
        page = urllib.request.urlopen(url, timeout=30).read()
        assert b"<html" in page.lower()
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def test_bag_with_compressed_images(tmp_path, ts):
    synthetic.write_episode(tmp_path / "ep", ts, synthetic.SynthSpec(duration_s=1.0,
                                                                     compressed=True))
    rec = FakeRec()
    result = log_bag(tmp_path / "ep", RigLogger(rec), image_rate_hz=5.0)
    assert not result.bad
    assert result.logged.get(topics.camera_color_compressed("head"), 0) >= 4
    assert result.logged.get(topics.camera_depth("head") + "/compressed", 0) >= 4
    (d,) = rec.paths()["cameras/head/depth"]
    assert isinstance(d, rr.DepthImage)
