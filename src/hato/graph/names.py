"""ROS name validation and resolution (namespaces, ``~``, remapping)."""

from __future__ import annotations

import re

_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_NODE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class InvalidNameError(ValueError):
    pass


def validate_node_name(name: str) -> str:
    if not isinstance(name, str) or not _NODE.match(name):
        raise InvalidNameError(
            f"invalid node name {name!r}: use letters, digits and underscores, not starting with a digit"
        )
    return name


def validate_namespace(ns: str) -> str:
    ns = ns or "/"
    if not ns.startswith("/"):
        ns = "/" + ns
    ns = ns.rstrip("/") or "/"
    if ns != "/":
        for tok in ns[1:].split("/"):
            if not _TOKEN.match(tok):
                raise InvalidNameError(f"invalid namespace {ns!r}: bad token {tok!r}")
    return ns


def resolve(name: str, namespace: str, node_name: str) -> str:
    """Fully qualified name of a topic: absolute, relative to the namespace, or private (``~``)."""
    if not isinstance(name, str) or not name:
        raise InvalidNameError(f"invalid topic name {name!r}: empty")
    if name.startswith("~"):
        base = namespace.rstrip("/") + "/" + node_name
        name = base + name[1:]
    elif not name.startswith("/"):
        name = namespace.rstrip("/") + "/" + name
    if name.endswith("/") and name != "/":
        raise InvalidNameError(f"invalid topic name {name!r}: ends with '/'")
    for tok in name[1:].split("/"):
        if not _TOKEN.match(tok):
            raise InvalidNameError(
                f"invalid topic name {name!r}: token {tok!r} must be letters, digits and "
                "underscores, not starting with a digit"
            )
    return name
