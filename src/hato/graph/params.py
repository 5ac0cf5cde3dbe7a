"""Typed ROS parameters with rclpy's classes and exceptions (Cyclone DDS backend)."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import Any

from hato.graph.msgs import get_message


class ParameterException(Exception):
    """Base of the parameter errors; every message names the parameter."""


class ParameterNotDeclaredException(ParameterException):
    def __init__(self, name: str, node: str = "") -> None:
        super().__init__(f"parameter {name!r} is not declared" + (f" on node {node!r}" if node else ""))


class ParameterAlreadyDeclaredException(ParameterException):
    def __init__(self, name: str) -> None:
        super().__init__(f"parameter {name!r} is already declared")


class InvalidParameterTypeException(ParameterException):
    pass


class InvalidParameterValueException(ParameterException):
    pass


class ParameterImmutableException(ParameterException):
    pass


def ParameterDescriptor(**kwargs: Any):  # noqa: N802 - rclpy's name
    """rcl_interfaces/msg/ParameterDescriptor, as rclpy uses it (``description=...``)."""
    desc = get_message("rcl_interfaces/msg/ParameterDescriptor")()
    for k, v in kwargs.items():
        setattr(desc, k, v)
    return desc


class Parameter:
    class Type(enum.IntEnum):
        NOT_SET = 0
        BOOL = 1
        INTEGER = 2
        DOUBLE = 3
        STRING = 4
        BYTE_ARRAY = 5
        BOOL_ARRAY = 6
        INTEGER_ARRAY = 7
        DOUBLE_ARRAY = 8
        STRING_ARRAY = 9

        @classmethod
        def from_parameter_value(cls, value: Any) -> Parameter.Type:
            if value is None:
                return cls.NOT_SET
            if isinstance(value, bool):
                return cls.BOOL
            if isinstance(value, int):
                return cls.INTEGER
            if isinstance(value, float):
                return cls.DOUBLE
            if isinstance(value, str):
                return cls.STRING
            if isinstance(value, bytes | bytearray):
                return cls.BYTE_ARRAY
            if isinstance(value, list | tuple):
                if not value:
                    return cls.STRING_ARRAY  # an empty list types as ROS does: undecidable
                kinds = {type(v) for v in value}
                if kinds == {bool}:
                    return cls.BOOL_ARRAY
                if kinds == {int}:
                    return cls.INTEGER_ARRAY
                if kinds <= {int, float}:
                    return cls.DOUBLE_ARRAY
                if kinds == {str}:
                    return cls.STRING_ARRAY
            raise InvalidParameterTypeException(
                f"value {value!r} has no ROS parameter type (bool, int, float, str, bytes or a "
                "list of one of them)"
            )

    def __init__(self, name: str, type_: Parameter.Type | None = None, value: Any = None) -> None:
        if type_ is None:
            type_ = Parameter.Type.from_parameter_value(value)
        self.name = name
        self.type_ = Parameter.Type(type_)
        self.value = value

    def __repr__(self) -> str:
        return f"Parameter({self.name!r}, {self.type_.name}, {self.value!r})"


@dataclass
class SetParametersResult:
    successful: bool
    reason: str = ""


def coerce(name: str, declared: Parameter.Type, value: Any) -> Any:
    """Check ``value`` against a declared type; ints widen to doubles, nothing else converts."""
    T = Parameter.Type
    got = T.from_parameter_value(value)
    if got == declared or declared == T.NOT_SET:
        return list(value) if isinstance(value, tuple) else value
    if declared == T.DOUBLE and got == T.INTEGER:
        return float(value)
    if declared == T.DOUBLE_ARRAY and got in (T.INTEGER_ARRAY, T.DOUBLE_ARRAY):
        return [float(v) for v in value]
    if isinstance(value, list | tuple) and not value and declared.name.endswith("ARRAY"):
        return []
    raise InvalidParameterTypeException(
        f"parameter {name!r} is declared {declared.name.lower()} but was given {value!r} "
        f"({got.name.lower()})"
    )
