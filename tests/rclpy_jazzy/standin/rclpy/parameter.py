"""rclpy.parameter.Parameter with rclpy's type inference (an empty list is a BYTE_ARRAY, a
numpy integer is no parameter value at all) and its value checks."""

from __future__ import annotations

import array
from enum import Enum
from typing import Any


class Parameter:
    class Type(Enum):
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
            if isinstance(value, list | tuple | array.array):
                for kind, member in ((bytes, cls.BYTE_ARRAY), (bool, cls.BOOL_ARRAY),
                                     (int, cls.INTEGER_ARRAY), (float, cls.DOUBLE_ARRAY),
                                     (str, cls.STRING_ARRAY)):
                    if all(isinstance(v, kind) for v in value):
                        return member
                raise TypeError("The given value is not a list of one of the allowed types "
                                f"'{value}'.")
            raise TypeError(f"The given value is not one of the allowed types '{value}'.")

        def check(self, value: Any) -> bool:
            t = Parameter.Type
            seq = isinstance(value, list | tuple)
            return {
                t.NOT_SET: value is None,
                t.BOOL: isinstance(value, bool),
                t.INTEGER: isinstance(value, int),
                t.DOUBLE: isinstance(value, float),
                t.STRING: isinstance(value, str),
                t.BYTE_ARRAY: seq and all(isinstance(v, bytes) and len(v) == 1 for v in value),
                t.BOOL_ARRAY: seq and all(isinstance(v, bool) for v in value),
                t.INTEGER_ARRAY: (seq or isinstance(value, array.array))
                and all(isinstance(v, int) for v in value),
                t.DOUBLE_ARRAY: (seq or isinstance(value, array.array))
                and all(isinstance(v, float) for v in value),
                t.STRING_ARRAY: seq and all(isinstance(v, str) for v in value),
            }[self]

    def __init__(self, name: str, type_: Parameter.Type | None = None, value: Any = None) -> None:
        if type_ is None:
            type_ = Parameter.Type.from_parameter_value(value)
        if not isinstance(type_, Parameter.Type):
            raise TypeError("type must be an instance of 'Parameter.Type'")
        if not type_.check(value):
            raise ValueError(f"Type '{type_}' and value '{value}' do not agree")
        self._type_, self._name, self._value = type_, name, value

    @property
    def name(self) -> str:
        return self._name

    @property
    def type_(self) -> Parameter.Type:
        return self._type_

    @property
    def value(self) -> Any:
        return self._value

    def get_parameter_value(self):
        from rcl_interfaces.msg import ParameterValue

        pv = ParameterValue(type=self._type_.value)
        field = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value",
                 5: "byte_array_value", 6: "bool_array_value", 7: "integer_array_value",
                 8: "double_array_value", 9: "string_array_value"}.get(self._type_.value)
        if field:
            setattr(pv, field, list(self._value) if self._type_.value >= 5 else self._value)
        return pv

    def __repr__(self) -> str:
        return f"Parameter(name={self._name!r}, type_={self._type_}, value={self._value!r})"
