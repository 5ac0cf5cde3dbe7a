"""Command-line ROS arguments, params files and typed parameters, with clear errors."""

from __future__ import annotations

import pytest

from hato import graph
from hato.graph.args import RosArgsError, parse_ros_args, remove_ros_args, split_ros_args
from hato.graph.params import (
    InvalidParameterTypeException,
    ParameterAlreadyDeclaredException,
    ParameterNotDeclaredException,
)


def test_parse_yaml_typed_params_remaps_and_log_level():
    a = parse_ros_args(["-p", "rate:=100", "-p", "gain:=0.5", "-p", "on:=true", "-p", "name:=left",
                        "-p", "q:=[1.0, 2.0]", "-p", "sim_bridge:task:=block_stacking",
                        "-r", "chatter:=/talk", "--log-level", "debug"])
    assert a.params == [(None, "rate", 100), (None, "gain", 0.5), (None, "on", True),
                        (None, "name", "left"), (None, "q", [1.0, 2.0]),
                        ("sim_bridge", "task", "block_stacking")]
    assert a.remaps == [(None, "chatter", "/talk")] and a.log_level == "debug"


@pytest.mark.parametrize("bad, message", [
    (["-p", "rate"], "malformed parameter 'rate'"),
    (["-p"], "-p needs an argument"),
    (["--params-file", "/nonexistent/x.yaml"], "no such file"),
    (["--frobnicate"], "unknown ROS argument '--frobnicate'"),
    (["-r", "a:="], "empty target"),
])
def test_malformed_ros_args_are_named(bad, message):
    with pytest.raises(RosArgsError, match=message):
        parse_ros_args(bad)


def test_split_and_remove_ros_args():
    argv = ["prog", "--mine", "--ros-args", "-p", "a:=1", "--", "tail"]
    assert split_ros_args(argv) == (["prog", "--mine", "tail"], ["-p", "a:=1"])
    assert remove_ros_args(argv) == ["prog", "--mine", "tail"]


def test_parameters_from_cli_and_file_with_priorities(graph_context, tmp_path):
    f = tmp_path / "params.yaml"
    f.write_text(
        "/**:\n  ros__parameters:\n    rate: 10.0\n    shared: 3\n"
        "demo:\n  ros__parameters:\n    rate: 20.0\n    nested:\n      gain: 0.25\n"
        "other:\n  ros__parameters:\n    rate: 99.0\n"
    )
    node = graph.Node("demo", cli_args=["--ros-args", "--params-file", str(f), "-p", "shared:=7",
                                        "-p", "other:rate:=1.0"])
    assert node.declare_parameter("rate", 1.0).value == 20.0  # node entry beats the wildcard
    assert node.declare_parameter("shared", 0).value == 7  # -p beats the file
    assert node.declare_parameter("nested.gain", 1.0).value == 0.25
    assert node.declare_parameter("untouched", "x").value == "x"
    node.destroy_node()


def test_parameter_errors_name_the_parameter(graph_context):
    node = graph.Node("typed", cli_args=["--ros-args", "-p", "rate:=fast", "-p", "count:=2.5",
                                         "-p", "scale:=2"])
    with pytest.raises(InvalidParameterTypeException, match="'rate' is declared double"):
        node.declare_parameter("rate", 100.0)
    with pytest.raises(InvalidParameterTypeException, match="'count' is declared integer"):
        node.declare_parameter("count", 1)
    assert node.declare_parameter("scale", 1.0).value == 2.0  # an int widens to a double
    with pytest.raises(ParameterNotDeclaredException, match="'missing' is not declared"):
        node.get_parameter("missing")
    with pytest.raises(ParameterAlreadyDeclaredException):
        node.declare_parameter("scale", 1.0)
    res = node.set_parameters([graph.Parameter("scale", value="big")])
    assert not res[0].successful and "scale" in res[0].reason
    node.destroy_node()


def test_descriptions_are_kept(graph_context):
    node = graph.Node("described")
    node.declare_parameter("rate_hz", 100.0, graph.ParameterDescriptor(description="control rate"))
    assert node.describe_parameter("rate_hz").description == "control rate"
    node.destroy_node()


def test_names_namespaces_and_remapping(graph_context):
    node = graph.Node("arm", namespace="left",
                      cli_args=["--ros-args", "-r", "cmd:=/robot/cmd", "-r", "__node:=left_arm"])
    assert node.get_fully_qualified_name() == "/left/left_arm"
    assert node.resolve_topic_name("state") == "/left/state"
    assert node.resolve_topic_name("~/debug") == "/left/left_arm/debug"
    assert node.resolve_topic_name("cmd") == "/robot/cmd"
    with pytest.raises(ValueError, match="invalid topic name"):
        node.resolve_topic_name("/bad//name")
    with pytest.raises(ValueError, match="invalid node name"):
        graph.Node("1bad")
    node.destroy_node()


def test_bad_domain_id_is_named(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", "999")
    with pytest.raises(ValueError, match="0-232"):
        graph.init(args=[])
    assert not graph.ok()
