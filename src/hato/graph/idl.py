"""Cyclone DDS topic types that declare a ROS message faithfully.

The payload itself is serialized by rosbags and handed to Cyclone raw (fast for images); the
IdlStruct built here only gives the DDS topic its rmw-style type name
(``pkg::msg::dds_::Type_``) and a type description that matches the message's layout. Final
(non-appendable) structs without keys or optional members, so Cyclone stays on XCDR1 as ROS does.
"""

from __future__ import annotations

from functools import cache
from typing import Any

from cyclonedds.idl import IdlStruct, make_idl_struct
from cyclonedds.idl import types as t

from hato.graph.msgs import dds_type_name, typestore

_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4
_PRIMITIVES: dict[str, Any] = {
    "bool": bool,
    "byte": t.byte,
    "char": t.uint8,
    "int8": t.int8,
    "uint8": t.uint8,
    "int16": t.int16,
    "uint16": t.uint16,
    "int32": t.int32,
    "uint32": t.uint32,
    "int64": t.int64,
    "uint64": t.uint64,
    "float32": t.float32,
    "float64": t.float64,
}


def _annotation(node: tuple) -> Any:
    kind, detail = node
    if kind == _BASE:
        base, bound = detail
        if base in ("string", "wstring"):
            return t.bounded_str[bound] if bound else str
        return _PRIMITIVES[base]
    if kind == _NAME:
        return idl_struct(detail)
    inner, size = detail
    if kind == _ARRAY:
        return t.array[_annotation(inner), size]
    return t.sequence[_annotation(inner), size] if size else t.sequence[_annotation(inner)]


@cache
def idl_struct(type_name: str) -> type[IdlStruct]:
    """The IdlStruct class for a ROS message type name (``pkg/msg/Type``)."""
    _consts, fields = typestore().fielddefs[type_name]
    members = {fname: _annotation(node) for fname, node in fields}
    class_name = type_name.replace("/", "_")
    return make_idl_struct(class_name, dds_type_name(type_name), members)
