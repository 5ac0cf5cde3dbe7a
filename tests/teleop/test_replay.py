"""The quest_reader's replay source reads the controller stream of a recorded bag."""

from __future__ import annotations

import numpy as np
import pytest
from hato_teleop.replay import load_controller_stream

from hato import topics


def write_bag(path, n: int = 5) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from hato.graph.msgs import typestore

    ts = typestore()
    Pose = ts.types["geometry_msgs/msg/PoseStamped"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    P = ts.types["geometry_msgs/msg/Pose"]
    Point = ts.types["geometry_msgs/msg/Point"]
    Quat = ts.types["geometry_msgs/msg/Quaternion"]
    Inp = ts.types["hato_msgs/msg/ControllerInput"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cp = w.add_connection(topics.quest_pose("right"), Pose.__msgtype__, typestore=ts)
        ci = w.add_connection(topics.quest_input("right"), Inp.__msgtype__, typestore=ts)
        for k in range(n):
            t_ns = 1_000_000_000 + k * 13_888_889
            h = Header(stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id="quest")
            pose = Pose(header=h, pose=P(position=Point(x=0.01 * k, y=-0.3, z=-0.2),
                                         orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0)))
            inp = Inp(header=h, trigger=0.9, grip=0.1 * k,
                      thumbstick=np.array([0.0, 0.5], dtype=np.float32),
                      primary_button=k == 2, secondary_button=False, thumbstick_pressed=False,
                      thumb_rest_touched=True, trigger_pressed=True, grip_pressed=False)
            w.write(ci, t_ns, ts.serialize_cdr(inp, Inp.__msgtype__))
            w.write(cp, t_ns + 1000, ts.serialize_cdr(pose, Pose.__msgtype__))


def test_replay_loads_poses_and_inputs_in_time_order(tmp_path):
    bag = tmp_path / "demo"
    write_bag(bag)
    samples = load_controller_stream(bag)
    assert len(samples) == 10
    stamps = [s.t_ns for s in samples]
    assert stamps[0] == 0 and stamps == sorted(stamps)
    poses = [s.pose for s in samples if s.pose is not None]
    inputs = [s.state for s in samples if s.state is not None]
    assert [round(p[0, 3], 3) for p in poses] == [0.0, 0.01, 0.02, 0.03, 0.04]
    assert inputs[3].grip == pytest.approx(0.3) and inputs[2].primary_button
    assert inputs[0].thumbstick == pytest.approx((0.0, 0.5)) and inputs[0].trigger_pressed
    assert all(s.side == "right" for s in samples)


def test_replay_of_a_missing_bag_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_controller_stream(tmp_path / "nope")
