"""Message classes shaped like the ones rosidl_generator_py generates for ROS 2 Jazzy.

``import sensor_msgs.msg`` (any package of ROS 2 Jazzy's standard interfaces, and hato_msgs from
its .msg files) yields classes that behave as the generated ones do:

- ``__slots__``: assigning a field the message lacks raises AttributeError, and the constructor
  takes known fields only.
- Setters as generated with Jazzy's default (``ROS_PYTHON_CHECK_FIELDS`` unset): numeric
  sequences are converted to ``array.array`` and fixed-size numeric arrays to numpy arrays of the
  field's dtype; everything else is stored as given. ``ROS_PYTHON_CHECK_FIELDS=1`` turns on the
  generated setters' type assertions here as it does there.
- Publishing (:func:`validate`) checks what rclpy's C conversion asserts: a float field holds a
  Python float (an int or a numpy float32 is not one), an int field an int, a bool field a bool,
  a string field a str, nested fields their own message class, fixed arrays their size and dtype.
  In a release build of rclpy those asserts are compiled out and a wrong type is read as garbage,
  so a message that fails here is wrong on a robot too.

Definitions come from rosbags' ROS 2 Jazzy type store (the same .msg text rosidl reads).
"""

from __future__ import annotations

import array
import importlib.abc
import importlib.machinery
import math
import os
import re
import sys
import types
from collections import UserList, UserString
from collections.abc import Sequence, Set
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4
# ROS base type -> (python type, array.array typecode or None, numpy dtype or None, range)
_INT_RANGE = {f"int{b}": (-(2 ** (b - 1)), 2 ** (b - 1)) for b in (8, 16, 32, 64)}
_INT_RANGE |= {f"uint{b}": (0, 2 ** b) for b in (8, 16, 32, 64)}
_INT_RANGE["char"] = (0, 256)  # ROS 2 .msg char is uint8
_TYPECODE = {"float32": "f", "float64": "d", "int8": "b", "uint8": "B", "int16": "h",
             "uint16": "H", "int32": "i", "uint32": "I", "int64": "q", "uint64": "Q", "char": "B"}
_FLOAT_BOUND = {"float32": 3.402823466e38, "float64": 1.7976931348623157e308}
_IDL_NAME = {"float32": "float", "float64": "double", "bool": "boolean", "byte": "octet",
             "char": "uint8"}
CHECK_FIELDS = os.environ.get("ROS_PYTHON_CHECK_FIELDS") == "1"
_DEFAULTS = {("geometry_msgs/msg/Quaternion", "w"): 1.0}  # defaults written in the .msg files


def _python_type(base: str) -> type:
    if base == "bool":
        return bool
    if base in _FLOAT_BOUND:
        return float
    if base == "byte":
        return bytes
    if base in ("string", "wstring"):
        return str
    return int


def _check_scalar(field: str, base: str, bound: int, value: Any) -> None:
    kind = _python_type(base)
    if not isinstance(value, kind):
        raise AssertionError(f"The '{field}' field must be of type '{kind.__name__}', "
                             f"got {type(value).__name__}")
    if base in _INT_RANGE:
        lo, hi = _INT_RANGE[base]
        if not lo <= value < hi:
            raise AssertionError(f"The '{field}' field must be an integer in [{lo}, {hi - 1}]")
    elif base in _FLOAT_BOUND:
        b = _FLOAT_BOUND[base]
        if (value < -b or value > b) and not math.isinf(value):
            raise AssertionError(f"The '{field}' field must be a {_IDL_NAME[base]} in [-{b}, {b}]")
    elif base == "byte" and len(value) != 1:
        raise AssertionError(f"The '{field}' field must be of type 'bytes' with length 1")
    elif kind is str and bound and len(value) > bound:
        raise AssertionError(f"The '{field}' field must be a string not longer than {bound}")


class _Field:
    """One message field: its definition and the setter checks rosidl generates for it."""

    def __init__(self, owner: str, name: str, node: tuple) -> None:
        self.owner, self.name = owner, name
        self.kind, detail = node
        self.size = self.bound = 0
        if self.kind in (_ARRAY, _SEQUENCE):
            inner, n = detail
            self.size, self.bound = (n, 0) if self.kind == _ARRAY else (0, n)
            self.inner_kind, inner_detail = inner
        else:
            self.inner_kind, inner_detail = self.kind, detail
        if self.inner_kind == _BASE:
            self.base, self.strbound = inner_detail
            self.nested = None
        else:
            self.base, self.strbound, self.nested = None, 0, inner_detail

    def idl(self) -> str:
        inner = (self.nested.replace("/msg/", "/") if self.nested else
                 _IDL_NAME.get(self.base, self.base) + (f"<{self.strbound}>" if self.strbound else ""))
        if self.kind == _ARRAY:
            return f"{inner}[{self.size}]"
        if self.kind == _SEQUENCE:
            return f"sequence<{inner}{', ' + str(self.bound) if self.bound else ''}>"
        return inner

    def default(self) -> Any:
        if self.kind == _ARRAY:
            if self.base in _TYPECODE:
                return np.zeros(self.size, dtype=_dtype(self.base))
            return [self._scalar_default() for _ in range(self.size)]
        if self.kind == _SEQUENCE:
            return array.array(_TYPECODE[self.base]) if self.base in _TYPECODE else []
        return _DEFAULTS.get((self.owner, self.name), self._scalar_default())

    def _scalar_default(self) -> Any:
        if self.nested:
            return message_class(self.nested)()
        kind = _python_type(self.base)
        return {bool: False, float: 0.0, str: "", bytes: b"\x00"}.get(kind, 0)

    def assign(self, value: Any) -> Any:
        """What the generated setter stores for ``value``."""
        if CHECK_FIELDS:
            return self.convert(value)
        if self.base in _TYPECODE and self.kind == _ARRAY:
            return np.array(value, dtype=_dtype(self.base))
        if self.base in _TYPECODE and self.kind == _SEQUENCE:
            return array.array(_TYPECODE[self.base], value)
        return value

    def convert(self, value: Any) -> Any:
        """Check ``value`` as the generated setter does with field checks on; return what it
        stores."""
        if self.kind == _BASE:
            _check_scalar(self.name, self.base, self.strbound, value)
            return value
        if self.kind == _NAME:
            cls = message_class(self.nested)
            if not isinstance(value, cls):
                raise AssertionError(f"The '{self.name}' field must be a sub message of type "
                                     f"'{cls.__name__}', got {type(value).__name__}")
            return value
        numeric = self.base in _TYPECODE
        if numeric and self.kind == _ARRAY and isinstance(value, np.ndarray):
            if value.dtype != _dtype(self.base) or value.size != self.size:
                raise AssertionError(f"The '{self.name}' numpy.ndarray() must have the dtype of "
                                     f"'{np.dtype(_dtype(self.base))}' and a size of {self.size}")
            return value
        if numeric and self.kind == _SEQUENCE and isinstance(value, array.array):
            if value.typecode != _TYPECODE[self.base]:
                raise AssertionError(f"The '{self.name}' array.array() must have the type code "
                                     f"of '{_TYPECODE[self.base]}'")
            if self.bound and len(value) > self.bound:
                raise AssertionError(f"The '{self.name}' array.array() must have a size <= {self.bound}")
            return value
        if not (isinstance(value, Sequence | Set | UserList)
                and not isinstance(value, str | UserString)):
            raise AssertionError(f"The '{self.name}' field must be a set or sequence, got "
                                 f"{type(value).__name__} (a numpy array is neither: use "
                                 "array.array or a list)")
        if self.kind == _ARRAY and len(value) != self.size:
            raise AssertionError(f"The '{self.name}' field must have length {self.size}")
        if self.bound and len(value) > self.bound:
            raise AssertionError(f"The '{self.name}' field must have length <= {self.bound}")
        for v in value:
            if self.nested:
                if not isinstance(v, message_class(self.nested)):
                    raise AssertionError(f"The '{self.name}' field must hold "
                                         f"{self.nested} messages, got {type(v).__name__}")
            else:
                _check_scalar(self.name, self.base, self.strbound, v)
        if numeric:
            if self.kind == _ARRAY:
                return np.array(value, dtype=_dtype(self.base))
            return array.array(_TYPECODE[self.base], value)
        return value


def _dtype(base: str) -> Any:
    return np.dtype("uint8" if base == "char" else base)


def _snake(name: str) -> str:
    return re.sub(r"(?<=[a-z0-9])(?=[A-Z])|(?<=[A-Z])(?=[A-Z][a-z])", "_", name).lower()


class _Metaclass(type):
    """Base of the per-message metaclasses (Metaclass_JointState, ...): rclpy asks the message
    class's metaclass for its type support and imports it on first use."""

    _TYPE_SUPPORT = None
    _TYPE_NAME = ""

    @classmethod
    def __import_type_support__(cls) -> None:
        cls._TYPE_SUPPORT = f"rosidl_typesupport_c:{cls._TYPE_NAME}"


@cache
def typestore():
    store = get_typestore(Stores.ROS2_JAZZY)
    folder = Path(os.environ.get("HATO_MSGS_DIR") or
                  Path(__file__).resolve().parents[3] / "hato_msgs" / "msg")
    defs: dict[str, Any] = {}
    for path in sorted(folder.glob("*.msg")):
        defs.update(get_types_from_msg(path.read_text(), f"hato_msgs/msg/{path.stem}"))
    store.register(defs)
    return store


@cache
def message_class(type_name: str) -> type:
    try:
        consts, fields = typestore().fielddefs[type_name]
    except KeyError:
        raise ImportError(f"no message type {type_name}") from None
    pkg, _, name = type_name.split("/")
    table = {f: _Field(type_name, f, node) for f, node in fields}

    def __init__(self, **kwargs: Any) -> None:  # noqa: N807
        unknown = sorted(k for k in kwargs if k not in table)
        assert not unknown, "Invalid arguments passed to constructor: " + ", ".join(unknown)
        for f, spec in table.items():
            setattr(self, f, kwargs[f] if f in kwargs else spec.default())

    def __eq__(self, other: Any) -> bool:  # noqa: N807
        if not isinstance(other, self.__class__):
            return False
        return all(np.array_equal(getattr(self, f), getattr(other, f))
                   if isinstance(getattr(self, f), np.ndarray) else
                   getattr(self, f) == getattr(other, f) for f in table)

    def __repr__(self) -> str:  # noqa: N807
        inner = ", ".join(f"{f}={getattr(self, f)!r}" for f in table)
        return f"{pkg}.msg.{name}({inner})"

    def prop(spec: _Field) -> property:
        def get(self):
            return getattr(self, "_" + spec.name)

        def put(self, value):
            object.__setattr__(self, "_" + spec.name, spec.assign(value))

        return property(get, put, doc=f"Message field '{spec.name}'.")

    namespace: dict[str, Any] = {
        "__slots__": tuple("_" + f for f in table) + ("_check_fields",),
        "__module__": f"{pkg}.msg._{_snake(name)}",
        "__init__": __init__, "__eq__": __eq__, "__repr__": __repr__, "__hash__": None,
        "_type_name": type_name,
        "_fields_and_field_types": {f: s.idl() for f, s in table.items()},
        "get_fields_and_field_types": classmethod(lambda cls: dict(cls._fields_and_field_types)),
    }
    namespace.update({f: prop(s) for f, s in table.items()})
    for const_name, const_type, value in consts:
        # rosidl makes a byte (octet) constant a 1-byte bytes object, as it does byte fields
        namespace[const_name] = bytes([value]) if const_type == "byte" else value
    meta = type(f"Metaclass_{name}", (_Metaclass,), {"_TYPE_SUPPORT": None,
                                                    "_TYPE_NAME": type_name})
    return meta(name, (), namespace)


def validate(msg: Any, path: str = "") -> None:
    """Raise TypeError naming the field when ``msg`` holds a value rclpy cannot convert."""
    type_name = type(msg)._type_name
    path = path or type_name
    for f, spec in field_specs(type_name).items():
        value = getattr(msg, f)
        try:
            spec.convert(value)
        except AssertionError as exc:
            raise TypeError(f"{path}.{f}: {exc}") from None
        if spec.nested:
            for i, item in enumerate(value if spec.kind != _NAME else [value]):
                validate(item, f"{path}.{f}" + (f"[{i}]" if spec.kind != _NAME else ""))


@cache
def field_specs(type_name: str) -> dict[str, _Field]:
    _, fields = typestore().fielddefs[type_name]
    return {f: _Field(type_name, f, node) for f, node in fields}


@cache
def packages() -> frozenset[str]:
    return frozenset(n.split("/")[0] for n in typestore().fielddefs)


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Makes ``<pkg>`` and ``<pkg>.msg`` importable for every package of the type store."""

    def find_spec(self, fullname, path, target=None):
        parts = fullname.split(".")
        if parts[0] not in packages() or len(parts) > 2 or (len(parts) == 2 and parts[1] != "msg"):
            return None
        return importlib.machinery.ModuleSpec(fullname, self, is_package=True)

    def create_module(self, spec):
        module = types.ModuleType(spec.name)
        module.__path__ = []
        return module

    def exec_module(self, module):
        parts = module.__name__.split(".")
        if len(parts) == 2:
            prefix = f"{parts[0]}/msg/"
            names = [n[len(prefix):] for n in typestore().fielddefs if n.startswith(prefix)]
            module.__getattr__ = lambda attr: _attr(prefix, names, module.__name__, attr)


def _attr(prefix: str, names: list[str], module: str, attr: str) -> type:
    if attr in names:
        return message_class(prefix + attr)
    raise AttributeError(f"module '{module}' has no attribute '{attr}'")


def install() -> None:
    packages()  # build the type store before the finder can be asked for anything
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())


def to_rosbags(msg: Any) -> Any:
    """The rosbags dataclass of a stand-in message (for CDR serialization)."""
    type_name = type(msg)._type_name
    store = typestore()
    values = {}
    for f, spec in field_specs(type_name).items():
        v = getattr(msg, f)
        if spec.nested:
            values[f] = [to_rosbags(x) for x in v] if spec.kind != _NAME else to_rosbags(v)
        elif spec.base in _TYPECODE and spec.kind != _BASE:
            values[f] = np.asarray(v, dtype=_dtype(spec.base))
        elif spec.kind == _BASE and spec.base == "byte":
            values[f] = v[0]  # rosbags holds a byte as an int
        else:
            values[f] = list(v) if spec.kind != _BASE else v
    return store.types[type_name](**values)


def from_rosbags(obj: Any, type_name: str) -> Any:
    cls = message_class(type_name)
    kwargs = {}
    for f, spec in field_specs(type_name).items():
        v = getattr(obj, f)
        if spec.nested:
            kwargs[f] = ([from_rosbags(x, spec.nested) for x in v] if spec.kind != _NAME
                         else from_rosbags(v, spec.nested))
        elif spec.base in _TYPECODE and spec.kind != _BASE:
            arr = np.asarray(v, dtype=_dtype(spec.base))
            if spec.kind == _SEQUENCE:
                seq = array.array(_TYPECODE[spec.base])
                seq.frombytes(arr.tobytes())
                arr = seq
            kwargs[f] = arr
        elif spec.kind == _BASE and spec.base == "byte":
            kwargs[f] = bytes([int(v)])
        elif spec.kind == _BASE and _python_type(spec.base) in (int, float, bool):
            kwargs[f] = _python_type(spec.base)(v)
        else:
            kwargs[f] = list(v) if spec.kind != _BASE else v
    return cls(**kwargs)
