"""The ROS 2 command line (``--ros-args ...``), parsed as rcl does.

Supported: ``-p/--param [node:]name:=value`` (value YAML-typed), ``--params-file FILE``,
``-r/--remap [node:]from:=to`` (including ``__node`` and ``__ns``), ``--log-level [name:=]LEVEL``,
``--enclave`` (accepted, ignored). A malformed argument raises :class:`RosArgsError` naming it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

_NAME_RE = re.compile(r"^[A-Za-z_~{][A-Za-z0-9_/~{}.]*$")


class RosArgsError(ValueError):
    """A malformed ROS command-line argument."""


@dataclass
class RosArgs:
    # (node name or None for all nodes, parameter name, value), in command-line order
    params: list[tuple[str | None, str, Any]] = field(default_factory=list)
    params_files: list[Path] = field(default_factory=list)
    # (node name or None, from, to)
    remaps: list[tuple[str | None, str, str]] = field(default_factory=list)
    log_level: str | None = None

    def extend(self, other: RosArgs) -> RosArgs:
        return RosArgs(
            self.params + other.params,
            self.params_files + other.params_files,
            self.remaps + other.remaps,
            other.log_level or self.log_level,
        )


def split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    """Split argv into (non-ROS arguments, ROS arguments), like rclpy.utilities.remove_ros_args."""
    plain: list[str] = []
    ros: list[str] = []
    inside = False
    for arg in argv:
        if arg == "--ros-args":
            inside = True
            continue
        if inside and arg == "--":
            inside = False
            continue
        (ros if inside else plain).append(arg)
    return plain, ros


def remove_ros_args(args: list[str]) -> list[str]:
    return split_ros_args(list(args))[0]


def _split_assignment(text: str, what: str) -> tuple[str | None, str, str]:
    if ":=" not in text:
        raise RosArgsError(f"malformed {what} {text!r}: expected name:=value")
    left, value = text.split(":=", 1)
    node = None
    if ":" in left:
        node, left = left.split(":", 1)
        if not node:
            raise RosArgsError(f"malformed {what} {text!r}: empty node name before ':'")
    if not left or not _NAME_RE.match(left):
        raise RosArgsError(f"malformed {what} {text!r}: {left!r} is not a valid name")
    return node, left, value


def parse_value(text: str) -> Any:
    """A command-line parameter value, typed as YAML types it (``3`` int, ``3.0`` float, ...)."""
    if text == "":
        return ""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise RosArgsError(f"parameter value {text!r} is not valid YAML: {exc}") from exc
    return text if value is None else value


def parse_ros_args(tokens: list[str]) -> RosArgs:
    """Parse the tokens that followed ``--ros-args``."""
    out = RosArgs()
    i = 0

    def take(flag: str) -> str:
        nonlocal i
        if i + 1 >= len(tokens):
            raise RosArgsError(f"{flag} needs an argument")
        i += 1
        return tokens[i]

    while i < len(tokens):
        tok = tokens[i]
        if tok in ("-p", "--param"):
            node, name, raw = _split_assignment(take(tok), "parameter")
            out.params.append((node, name, parse_value(raw)))
        elif tok == "--params-file":
            path = Path(take(tok))
            if not path.is_file():
                raise RosArgsError(f"--params-file {str(path)!r}: no such file")
            out.params_files.append(path)
        elif tok in ("-r", "--remap"):
            node, src, dst = _split_assignment(take(tok), "remapping")
            if not dst:
                raise RosArgsError(f"malformed remapping {tokens[i]!r}: empty target")
            out.remaps.append((node, src, dst))
        elif tok == "--log-level":
            value = take(tok)
            out.log_level = value.split(":=", 1)[1] if ":=" in value else value
        elif tok in ("-e", "--enclave"):
            take(tok)
        elif tok in ("--disable-rosout-logs", "--enable-rosout-logs", "--disable-stdout-logs",
                     "--enable-stdout-logs", "--disable-external-lib-logs"):
            pass
        else:
            raise RosArgsError(f"unknown ROS argument {tok!r} (known: -p, --params-file, -r, "
                               "--log-level, --enclave)")
        i += 1
    return out


def load_params_file(path: Path, node_fqn: str) -> dict[str, Any]:
    """Parameters for one node from a ROS 2 params file (``node: {ros__parameters: {...}}``).

    Keys may be the node's name, its fully qualified name, or the wildcards ``/**`` and ``**``.
    Nested mappings under ros__parameters become dotted names, as in ROS 2.
    """
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise RosArgsError(f"cannot read params file {str(path)!r}: {exc}") from exc
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise RosArgsError(f"params file {str(path)!r}: top level must be a mapping of node names")
    name = node_fqn.rsplit("/", 1)[-1]
    keys = ["/**", "**", name, node_fqn, node_fqn.lstrip("/")]
    out: dict[str, Any] = {}
    for key in keys:
        entry = doc.get(key)
        if entry is None:
            continue
        if not isinstance(entry, dict) or "ros__parameters" not in entry:
            raise RosArgsError(
                f"params file {str(path)!r}: entry {key!r} must hold a 'ros__parameters' mapping"
            )
        params = entry["ros__parameters"] or {}
        if not isinstance(params, dict):
            raise RosArgsError(f"params file {str(path)!r}: {key}.ros__parameters must be a mapping")
        out.update(_flatten(params))
    return out


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, name + "."))
        else:
            out[name] = v
    return out
