"""ROS 2 wire compatibility: a plain cyclonedds reader, written here from the rmw naming rules
without hato's runtime, receives a JointState and an Image from a hato node in another process
and decodes them with rosbags to the same values; ros_discovery_info lists the node."""


import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from cyclonedds._clayer import ddspy_take
from cyclonedds.core import InstanceState, Policy, Qos, SampleState, ViewState
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, bounded_str, float64, int32, sequence, uint8, uint32
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from rosbags.typesys import Stores, get_typestore

pytestmark = pytest.mark.graph
PUBLISHER = str(Path(__file__).with_name("wire_publisher.py"))
ANY = SampleState.Any | ViewState.Any | InstanceState.Any
ROS_QOS = Qos(Policy.Reliability.Reliable(max_blocking_time=100_000_000),
              Policy.History.KeepLast(10), Policy.Durability.Volatile,
              Policy.DataRepresentation(use_cdrv0_representation=True))


# The ROS 2 types as rmw_cyclonedds_cpp names them: pkg::msg::dds_::Type_
@dataclass
class Time_(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header_(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time_
    frame_id: str


@dataclass
class JointState_(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header_
    name: sequence[str]
    position: sequence[float64]
    velocity: sequence[float64]
    effort: sequence[float64]


@dataclass
class Image_(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header_
    height: uint32
    width: uint32
    encoding: str
    is_bigendian: uint8
    step: uint32
    data: sequence[uint8]


@dataclass
class Gid_(IdlStruct, typename="rmw_dds_common::msg::dds_::Gid_"):
    data: array[uint8, 16]


@dataclass
class NodeEntitiesInfo_(IdlStruct, typename="rmw_dds_common::msg::dds_::NodeEntitiesInfo_"):
    node_namespace: bounded_str[256]  # string<=256 in NodeEntitiesInfo.msg
    node_name: bounded_str[256]
    reader_gid_seq: sequence[Gid_]
    writer_gid_seq: sequence[Gid_]


@dataclass
class ParticipantEntitiesInfo_(IdlStruct,
                               typename="rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"):
    gid: Gid_
    node_entities_info_seq: sequence[NodeEntitiesInfo_]


# What rmw_cyclonedds_cpp configures for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (the test
# fixture's setting): loopback only, unicast discovery of the local participant indices.
LOCALHOST = ("<CycloneDDS><Domain><General><Interfaces><NetworkInterface address=\"127.0.0.1\"/>"
             "</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery>"
             "<ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>120"
             "</MaxAutoParticipantIndex><Peers><Peer Address=\"localhost\"/></Peers></Discovery>"
             "</Domain></CycloneDDS>")


def _participant(domain_id):
    domain = Domain(domain_id, LOCALHOST)
    dp = DomainParticipant(domain_id)
    dp._keep_domain = domain
    return dp


def _take_raw(reader, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        got = ddspy_take(reader._ref, ANY, 1)
        if not isinstance(got, int) and got and got[0][1].valid_data:
            return got[0][0]
        time.sleep(0.02)
    return None


def _take_typed(reader, timeout):
    """The next sample cyclonedds itself decodes (the publisher sends one every 50 ms)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for sample in reader.take(1):
            if sample is not None:
                return sample
        time.sleep(0.02)
    return None


def test_plain_cyclonedds_reader_decodes_hato_messages(graph_domain):
    child = subprocess.Popen([sys.executable, PUBLISHER], env=os.environ.copy(),
                             stderr=subprocess.PIPE, text=True)
    try:
        dp = _participant(graph_domain)
        js_reader = DataReader(dp, Topic(dp, "rt/wire/joints", JointState_, qos=ROS_QOS), qos=ROS_QOS)
        img_reader = DataReader(dp, Topic(dp, "rt/wire/image", Image_, qos=ROS_QOS), qos=ROS_QOS)
        store = get_typestore(Stores.ROS2_JAZZY)  # rosbags' own, independent of hato

        raw = _take_raw(js_reader, 15.0)
        assert raw is not None, "no JointState arrived on rt/wire/joints"
        js = store.deserialize_cdr(raw, "sensor_msgs/msg/JointState")
        assert js.name == ["shoulder", "elbow"] and js.header.frame_id == "base"
        np.testing.assert_array_equal(js.position, [0.25, -1.5])
        np.testing.assert_array_equal(js.velocity, [0.1, 0.2])
        assert (js.header.stamp.sec, js.header.stamp.nanosec) == (1_700_000_000, 123_456_789)
        typed = _take_typed(js_reader, 10.0)  # cyclonedds' own decoder agrees too
        assert typed is not None, "cyclonedds decoded no JointState on rt/wire/joints"
        assert list(typed.name) == ["shoulder", "elbow"] and typed.header.frame_id == "base"
        assert list(typed.position) == [0.25, -1.5] and list(typed.velocity) == [0.1, 0.2]
        assert (typed.header.stamp.sec, typed.header.stamp.nanosec) == (1_700_000_000,
                                                                        123_456_789)

        raw = _take_raw(img_reader, 10.0)
        assert raw is not None, "no Image arrived on rt/wire/image"
        img = store.deserialize_cdr(raw, "sensor_msgs/msg/Image")
        assert (img.height, img.width, img.encoding, img.step) == (48, 64, "rgb8", 192)
        expected = (np.arange(48 * 64 * 3) % 251).astype(np.uint8)
        np.testing.assert_array_equal(img.data, expected)

        handles = js_reader.get_matched_publications()
        qos = js_reader.get_matched_publication_data(handles[0]).qos
        assert Policy.Userdata(store.hash_rihs01("sensor_msgs/msg/JointState").join(
            ["typehash=", ";"]).encode()) in qos
    finally:
        child.send_signal(signal.SIGINT)
        child.wait(timeout=10)


def test_ros_discovery_info_lists_the_node(graph_domain):
    child = subprocess.Popen([sys.executable, PUBLISHER, "--ros-args", "-r", "__ns:=/wire"],
                             env=os.environ.copy())
    try:
        dp = _participant(graph_domain)
        latched = Qos(Policy.Reliability.Reliable(max_blocking_time=100_000_000),
                      Policy.History.KeepLast(1), Policy.Durability.TransientLocal,
                      Policy.DataRepresentation(use_cdrv0_representation=True))
        reader = DataReader(dp, Topic(dp, "ros_discovery_info", ParticipantEntitiesInfo_,
                                      qos=latched), qos=latched)
        writers = {}  # (namespace, name) -> number of writer gids, from the newest announcement
        end = time.monotonic() + 15
        while time.monotonic() < end and writers.get(("/wire", "wire_publisher")) != 2:
            for sample in reader.take(10):
                for ni in sample.node_entities_info_seq:
                    writers[(ni.node_namespace, ni.node_name)] = len(ni.writer_gid_seq)
            time.sleep(0.05)
        assert writers.get(("/wire", "wire_publisher")) == 2  # the node and its two publishers
    finally:
        child.send_signal(signal.SIGINT)
        child.wait(timeout=10)
