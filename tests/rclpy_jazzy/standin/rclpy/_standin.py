"""Bookkeeping of the rclpy stand-in: the ROS arguments parsed as rcl parses them, and a record of
every node built, for the harness's report (what was declared, published, subscribed, timed)."""

from __future__ import annotations

import fnmatch
import os
from typing import Any

import yaml

NODES: list[Any] = []  # every Node constructed in this process, in order
SUBSCRIPTIONS: list[Any] = []  # live subscriptions: what a publish() in this process reaches
PROBLEMS: list[str] = []  # what a DDS graph would refuse (type or QoS mismatches on a topic)
_STRENGTH = {"BEST_EFFORT": 0, "RELIABLE": 1, "VOLATILE": 0, "TRANSIENT_LOCAL": 1}


def qos_compatible(offered: Any, requested: Any) -> str | None:
    """Why a publisher's QoS cannot serve a subscription's (None when it can), as DDS decides."""
    for policy in ("reliability", "durability"):
        o, r = getattr(offered, policy).name, getattr(requested, policy).name
        if o in _STRENGTH and r in _STRENGTH and _STRENGTH[o] < _STRENGTH[r]:
            return f"{policy} offered {o} < requested {r}"
    return None


def deliver(publisher: Any, data: bytes) -> None:
    """Queue serialized bytes on every matching subscription of this process."""
    for sub in list(SUBSCRIPTIONS):
        if sub.topic_name != publisher.topic_name:
            continue
        if sub.msg_type._type_name != publisher.msg_type._type_name:
            problem = (f"{publisher.topic_name}: published as {publisher.msg_type._type_name}, "
                       f"subscribed as {sub.msg_type._type_name}")
            if problem not in PROBLEMS:
                PROBLEMS.append(problem)
            continue
        why = qos_compatible(publisher.qos_profile, sub.qos_profile)
        if why:
            problem = f"{publisher.topic_name}: incompatible QoS ({why})"
            if problem not in PROBLEMS:
                PROBLEMS.append(problem)
            continue
        sub.enqueue(data)
SPIN_S = float(os.environ.get("HATO_STANDIN_SPIN_S", "0.5"))
MIN_TIMER_CALLS = int(os.environ.get("HATO_STANDIN_TIMER_CALLS", "3"))


class RosArgsError(RuntimeError):
    """rcl's RCLInvalidROSArgsError: a malformed --ros-args section."""


_FLAGS = {"--disable-rosout-logs", "--enable-rosout-logs", "--disable-stdout-logs",
          "--enable-stdout-logs", "--disable-external-lib-logs", "--enable-external-lib-logs"}


def split_ros_args(args: list[str]) -> tuple[list[str], dict[str, Any]]:
    """(non-ROS arguments, parsed ROS arguments) of an argv, as rcl_parse_arguments does."""
    plain: list[str] = []
    parsed: dict[str, Any] = {"remaps": [], "params": [], "params_files": [], "log_levels": []}
    i, inside = 0, False
    while i < len(args):
        a = args[i]
        if a == "--ros-args":
            inside = True
        elif inside and a == "--":
            inside = False
        elif not inside:
            plain.append(a)
        elif a in ("-r", "--remap", "-p", "--param", "--params-file", "--log-level", "-e",
                   "--enclave"):
            if i + 1 >= len(args):
                raise RosArgsError(f"Couldn't parse trailing {a} flag. No argument given")
            value = args[i + 1]
            i += 1
            if a in ("-r", "--remap"):
                if ":=" not in value:
                    raise RosArgsError(f"Couldn't parse remap rule: '{a} {value}'")
                parsed["remaps"].append(tuple(value.split(":=", 1)))
            elif a in ("-p", "--param"):
                name, sep, text = value.partition(":=")
                if not sep or not name:
                    raise RosArgsError(f"Couldn't parse parameter override rule: '{a} {value}'")
                parsed["params"].append((name, parse_value(text)))
            elif a == "--params-file":
                parsed["params_files"].append(value)
            elif a == "--log-level":
                parsed["log_levels"].append(value)
        elif a not in _FLAGS:
            raise RosArgsError(f"Found unknown ROS argument {a!r}")
        i += 1
    return plain, parsed


def parse_value(text: str) -> Any:
    """A parameter value as rcl's YAML parser types it (bool, int, float, string, arrays)."""
    value = yaml.safe_load(text) if text.strip() else ""
    if value is None:
        return text
    if isinstance(value, list):
        kinds = {type(v) for v in value}
        if len(kinds) > 1:
            raise RosArgsError(f"Sequence should be of same type. Value type mismatch: {text!r}")
        if kinds - {bool, int, float, str}:
            raise RosArgsError(f"unsupported parameter array {text!r}")
        return value
    if isinstance(value, dict):
        raise RosArgsError(f"a parameter value cannot be a map: {text!r}")
    if not isinstance(value, bool | int | float | str):
        return text
    return value


def _flatten(prefix: str, tree: dict, out: dict[str, Any]) -> None:
    for key, value in tree.items():
        name = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict):
            _flatten(name, value, out)
        else:
            if isinstance(value, list):
                value = parse_value(yaml.safe_dump(value, default_flow_style=True))
            out[name] = value


def params_file_overrides(path: str, fq_name: str) -> dict[str, Any]:
    """The overrides a params file gives the node ``fq_name`` (``/ns/name``)."""
    try:
        with open(path) as f:
            data = yaml.safe_load(f) or {}
    except OSError as exc:
        raise RosArgsError(f"Couldn't open parameters file {path!r}: {exc}") from None
    if not isinstance(data, dict):
        raise RosArgsError(f"parameters file {path!r} is not a map of node names")
    out: dict[str, Any] = {}
    for key, body in data.items():
        pattern = key if str(key).startswith("/") else "/" + str(key)
        pattern = pattern.replace("/**", "/*")
        if fnmatch.fnmatchcase(fq_name, pattern) or fnmatch.fnmatchcase(fq_name, pattern + "/*"):
            if not isinstance(body, dict) or "ros__parameters" not in body:
                raise RosArgsError(f"{path}: node {key!r} has no ros__parameters")
            _flatten("", body["ros__parameters"] or {}, out)
    return out
