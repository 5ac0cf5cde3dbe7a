"""Message classes and CDR: defaults, numpy fields, byte-exact serialization, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from hato.graph import convert, msgs
from hato.graph.msgs import get_message


def test_messages_construct_with_ros_defaults():
    js = get_message("sensor_msgs/msg/JointState")()
    assert js.name == [] and js.position.size == 0 and js.header.frame_id == ""
    q = get_message("geometry_msgs/msg/Quaternion")()
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, 0.0, 1.0)  # the .msg default, as rclpy gives it
    ci = get_message("sensor_msgs/msg/CameraInfo")()
    assert ci.k.shape == (9,) and ci.k.dtype == np.float64


def test_numeric_fields_accept_lists_and_become_numpy():
    js = get_message("sensor_msgs/msg/JointState")()
    js.position = [1, 2, 3]
    assert js.position.dtype == np.float64 and js.position.tolist() == [1.0, 2.0, 3.0]
    with pytest.raises(AttributeError, match="no field 'positon'"):
        js.positon = [1.0]


def test_cdr_round_trip_and_bytes_match_rmw_layout():
    js = convert.joint_state(["a", "b"], [0.5, -1.0], stamp=convert.ns_to_stamp(1_500_000_007))
    data = msgs.serialize(js)
    assert data[:4] == b"\x00\x01\x00\x00"  # CDR little endian encapsulation
    back = msgs.deserialize(data, "sensor_msgs/msg/JointState")
    assert back.name == ["a", "b"] and back.position.tolist() == [0.5, -1.0]
    assert convert.stamp_to_ns(back.header.stamp) == 1_500_000_007
    # The same bytes cyclonedds' own XCDR1 serializer makes from the faithful IDL type.
    from hato.graph.idl import idl_struct

    S = idl_struct("sensor_msgs/msg/JointState")
    H = idl_struct("std_msgs/msg/Header")
    T = idl_struct("builtin_interfaces/msg/Time")
    sample = S(header=H(stamp=T(sec=1, nanosec=500_000_007), frame_id=""), name=["a", "b"],
               position=[0.5, -1.0], velocity=[], effort=[])
    assert sample.serialize() == data


def test_hato_msgs_are_read_from_the_msg_files():
    touch = get_message("hato_msgs/msg/TouchArray")()
    assert set(touch.get_fields_and_field_types()) == {"header", "finger_names",
                                                       "sensors_per_finger", "values"}
    touch.values = np.arange(30)
    back = msgs.deserialize(msgs.serialize(touch), "hato_msgs/msg/TouchArray")
    assert back.values.dtype == np.uint16 and back.values.tolist() == list(range(30))
    assert msgs.type_hash("hato_msgs/msg/TouchArray").startswith("RIHS01_")


def test_unknown_and_malformed_type_names_are_named():
    with pytest.raises(msgs.MessageTypeError, match="unknown message type 'foo_msgs/msg/Bar'"):
        get_message("foo_msgs/msg/Bar")
    with pytest.raises(msgs.MessageTypeError, match="malformed message type name"):
        get_message("JointState")
    assert msgs.normalize_type_name("sensor_msgs/JointState") == "sensor_msgs/msg/JointState"


def test_garbage_bytes_raise_valueerror_naming_the_type():
    with pytest.raises(ValueError, match="sensor_msgs/msg/JointState"):
        msgs.deserialize(b"\x00\x01\x00\x00\xff\xff", "sensor_msgs/msg/JointState")


def test_from_dict_builds_nested_messages_and_rejects_unknown_fields():
    ps = msgs.from_dict("geometry_msgs/msg/PoseStamped",
                        {"header": {"frame_id": "base"}, "pose": {"position": {"x": 1}}})
    assert ps.header.frame_id == "base" and ps.pose.position.x == 1.0 and ps.pose.orientation.w == 1
    with pytest.raises(ValueError, match="no field 'postion'"):
        msgs.from_dict("geometry_msgs/msg/Pose", {"postion": {}})


def test_image_numpy_helpers_round_trip():
    rgb = np.random.default_rng(0).integers(0, 255, (4, 5, 3), dtype=np.uint8)
    img = convert.numpy_to_image(rgb, "rgb8", frame_id="cam")
    assert (img.height, img.width, img.step) == (4, 5, 15)
    back = msgs.deserialize(msgs.serialize(img), "sensor_msgs/msg/Image")
    np.testing.assert_array_equal(convert.image_to_numpy(back), rgb)
    depth = np.arange(20, dtype=np.uint16).reshape(4, 5)
    np.testing.assert_array_equal(convert.image_to_numpy(convert.numpy_to_image(depth, "16UC1")), depth)
    with pytest.raises(ValueError, match="rgb8 needs dtype uint8"):
        convert.numpy_to_image(depth, "rgb8")
    img.height = 40
    with pytest.raises(ValueError, match="does not fit"):
        convert.image_to_numpy(img)


def test_pose_matrix_round_trip():
    T = np.eye(4)
    c, s = np.cos(0.3), np.sin(0.3)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [0.1, 0.2, 0.3]
    np.testing.assert_allclose(convert.pose_to_matrix(convert.matrix_to_pose(T)), T, atol=1e-12)
    bad = convert.matrix_to_pose(T)
    bad.orientation.w = float("nan")
    with pytest.raises(ValueError):
        convert.pose_to_matrix(bad)


def test_trailing_slack_from_fast_dds_is_read_and_cut_off():
    # rmw_fastrtps sizes serialized messages by its estimate: a 68-byte JointState came as 76
    js = msgs.get_message("sensor_msgs/msg/JointState")(name=["a", "b"], position=[1.0, 2.0])
    exact = msgs.serialize(js)
    slack = exact + b"\x72\x2a\x00\x00\x00\x00\x00\x00"
    assert list(msgs.decode_cdr(slack, "sensor_msgs/msg/JointState").name) == ["a", "b"]
    assert list(msgs.deserialize(slack, "sensor_msgs/msg/JointState").position) == [1.0, 2.0]
    assert msgs.exact_cdr(slack, "sensor_msgs/msg/JointState") == exact
    assert msgs.exact_cdr(exact, "sensor_msgs/msg/JointState") == exact
    with pytest.raises(ValueError, match="truncated|cannot decode"):
        msgs.decode_cdr(exact[:20], "sensor_msgs/msg/JointState")
    assert msgs.exact_cdr(b"garbage", "sensor_msgs/msg/JointState") == b"garbage"  # kept whole
