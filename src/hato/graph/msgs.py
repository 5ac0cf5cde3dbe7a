"""Message types: ROS 2 Jazzy's standard types plus ``hato_msgs``, on both backends.

On the Cyclone DDS backend the definitions come from ``rosbags``' Jazzy type store, and the
``hato_msgs/msg/*.msg`` files are read at run time (the same files colcon builds on a ROS 2
machine, so there is no second copy of a definition). Each type gets a Python class that can be
built with defaults (``JointState()``), like an rclpy message, and whose numeric arrays are numpy
arrays. Serialization is rosbags' CDR, byte-identical to what rmw_cyclonedds_cpp sends.

With rclpy present, :func:`get_message` returns the generated rclpy classes instead.
"""

from __future__ import annotations

import dataclasses
import importlib
import os
import threading
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from hato.graph import backend

_NUMPY_DTYPES = {
    "bool": np.bool_,
    "byte": np.uint8,
    "char": np.uint8,
    "int8": np.int8,
    "uint8": np.uint8,
    "int16": np.int16,
    "uint16": np.uint16,
    "int32": np.int32,
    "uint32": np.uint32,
    "int64": np.int64,
    "uint64": np.uint64,
    "float32": np.float32,
    "float64": np.float64,
}
_SCALAR_DEFAULTS = {"bool": False, "float32": 0.0, "float64": 0.0, "string": "", "wstring": ""}
# Non-zero defaults declared in the standard .msg files (rosbags keeps no defaults).
_FIELD_DEFAULTS = {("geometry_msgs/msg/Quaternion", "w"): 1.0}

# Node types in rosbags field definitions.
_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4

_lock = threading.RLock()
_known: set[str] = set()  # type names whose classes exist (skips re-validation on hot paths)


class MessageTypeError(LookupError):
    """An unknown or malformed message type name."""


def hato_msgs_dir() -> Path:
    """Where the hato_msgs .msg files are: $HATO_MSGS_DIR, the source tree, or the ament share."""
    env = os.environ.get("HATO_MSGS_DIR")
    candidates = [Path(env)] if env else []
    candidates.append(Path(__file__).resolve().parents[3] / "hato_msgs" / "msg")
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidates.append(Path(prefix) / "share" / "hato_msgs" / "msg")
    for c in candidates:
        if c.is_dir() and any(c.glob("*.msg")):
            return c
    raise FileNotFoundError(
        "hato_msgs message definitions not found (looked in: "
        + ", ".join(str(c) for c in candidates)
        + "); set HATO_MSGS_DIR to the hato_msgs/msg folder"
    )


@cache
def typestore() -> Typestore:
    """The one type registry: ROS 2 Jazzy's standard types plus hato_msgs."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for path in sorted(hato_msgs_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"hato_msgs/msg/{path.stem}"))
    store.register(types)
    return store


def normalize_type_name(name: str) -> str:
    """Accept ``pkg/msg/Type``, ``pkg/Type`` or ``pkg.msg.Type``; return ``pkg/msg/Type``."""
    if not isinstance(name, str) or not name:
        raise MessageTypeError(f"message type name must be a non-empty string, got {name!r}")
    parts = name.replace(".", "/").split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise MessageTypeError(
            f"malformed message type name {name!r}: expected 'pkg/msg/Type', e.g. "
            "'sensor_msgs/msg/JointState'"
        )
    return "/".join(parts)


def type_name_of(msg_or_class: Any) -> str:
    """``pkg/msg/Type`` of a message instance or class, for either backend."""
    cls = msg_or_class if isinstance(msg_or_class, type) else type(msg_or_class)
    name = getattr(cls, "__msgtype__", None)
    if name:
        return name
    module = cls.__module__.split(".")  # rclpy: sensor_msgs.msg._joint_state
    if len(module) >= 2 and module[1] == "msg":
        return f"{module[0]}/msg/{cls.__name__}"
    raise MessageTypeError(f"{cls!r} is not a ROS message class")


def dds_type_name(type_name: str) -> str:
    """``sensor_msgs/msg/JointState`` -> ``sensor_msgs::msg::dds_::JointState_`` (rmw naming)."""
    pkg, kind, name = normalize_type_name(type_name).split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


class Message:
    """Base of the generated message classes (Cyclone DDS backend)."""

    __msgtype__: str = ""
    _array_fields: dict[str, Any] = {}

    def __setattr__(self, name: str, value: Any) -> None:
        dtype = self._array_fields.get(name)
        if dtype is not None:
            value = _coerce_array(value, dtype)
        elif name not in self.__dataclass_fields__:
            raise AttributeError(f"{self.__msgtype__} has no field {name!r}")
        object.__setattr__(self, name, value)

    @classmethod
    def get_fields_and_field_types(cls) -> dict[str, str]:
        return dict(cls._field_types)

    def __repr__(self) -> str:
        inner = ", ".join(f"{f}={getattr(self, f)!r}" for f in self.__dataclass_fields__)
        return f"{self.__msgtype__.replace('/msg/', '.msg.')}({inner})"


def _field_type_string(node: tuple) -> str:
    kind, detail = node
    if kind == _BASE:
        base, bound = detail
        return f"{base}<={bound}" if bound else base
    if kind == _NAME:
        return detail
    inner, size = detail
    if kind == _ARRAY:
        return f"{_field_type_string(inner)}[{size}]"
    return f"sequence<{_field_type_string(inner)}{', ' + str(size) if size else ''}>"


def _default_factory(node: tuple):
    kind, detail = node
    if kind == _BASE:
        base = detail[0]
        value = _SCALAR_DEFAULTS.get(base, 0)
        return lambda: value
    if kind == _NAME:
        cls = _message_class(detail)
        return cls
    inner, size = detail
    if inner[0] == _BASE and inner[1][0] in _NUMPY_DTYPES:
        dtype = _NUMPY_DTYPES[inner[1][0]]
        n = size if kind == _ARRAY else 0
        return lambda: np.zeros(n, dtype=dtype)
    if kind == _ARRAY:
        element = _default_factory(inner)
        return lambda: [element() for _ in range(size)]
    if inner[0] == _NAME:
        _message_class(inner[1])  # make sure nested classes exist before deserialising
    return list


_MISSING = object()


def _coerce_array(value: Any, dtype: np.dtype) -> np.ndarray:
    if type(value) is np.ndarray and value.dtype == dtype:
        return value
    if isinstance(value, bytes | bytearray | memoryview) and dtype == np.uint8:
        return np.frombuffer(value, dtype=np.uint8)
    value = np.asarray(value, dtype=dtype)
    return value if value.ndim == 1 else value.reshape(-1)


def _make_init(fields: list, factories: dict[str, Any], arrays: dict[str, np.dtype]):
    """A positional/keyword __init__ that assigns directly (rosbags builds messages with it)."""
    names = [f for f, _ in fields]
    lines = [f"def __init__(self{''.join(f', {n}=_MISSING' for n in names)}):"]
    for n in names:
        default = f"_factories[{n!r}]()"
        if n in arrays:
            lines.append(f"    _set(self, {n!r}, {default} if {n} is _MISSING else "
                         f"_coerce({n}, _arrays[{n!r}]))")
        else:
            lines.append(f"    _set(self, {n!r}, {default} if {n} is _MISSING else {n})")
    if not names:
        lines.append("    pass")
    env = {"_MISSING": _MISSING, "_factories": factories, "_arrays": arrays,
           "_coerce": _coerce_array, "_set": object.__setattr__}
    exec("\n".join(lines), env)  # noqa: S102 - generated from the type's own field names
    return env["__init__"]


@cache
def _message_class(type_name: str) -> type:
    """Build (once) the Python class of a type, and of every type it contains."""
    with _lock:
        store = typestore()
        if type_name not in store.fielddefs:
            raise MessageTypeError(
                f"unknown message type {type_name!r} (not a ROS 2 Jazzy standard type nor in "
                "hato_msgs/msg)"
            )
        _consts, fields = store.fielddefs[type_name]
        spec = []
        factories: dict[str, Any] = {}
        arrays: dict[str, Any] = {}
        types: dict[str, str] = {}
        for fname, node in fields:
            factory = _default_factory(node)
            if (type_name, fname) in _FIELD_DEFAULTS:
                value = _FIELD_DEFAULTS[(type_name, fname)]
                factory = lambda value=value: value  # noqa: E731
            spec.append((fname, Any, dataclasses.field(default_factory=factory)))
            factories[fname] = factory
            types[fname] = _field_type_string(node)
            kind, detail = node
            if kind in (_ARRAY, _SEQUENCE) and detail[0][0] == _BASE:
                dtype = _NUMPY_DTYPES.get(detail[0][1][0])
                if dtype is not None:
                    arrays[fname] = np.dtype(dtype)
        short = type_name.split("/")[-1]
        cls = dataclasses.make_dataclass(short, spec, bases=(Message,), repr=False, eq=True,
                                         init=False)
        cls.__init__ = _make_init(fields, factories, arrays)
        cls.__msgtype__ = type_name
        cls._array_fields = arrays
        cls._field_types = types
        cls.__module__ = "hato.graph.msgs.generated"
        cls.__qualname__ = type_name.replace("/", "__")
        for cname, _ctype, cvalue in _consts:
            setattr(cls, cname, cvalue)
        # rosbags constructs deserialised messages from store.types; point it at our class before
        # its deserialiser for this type is generated and cached.
        if type_name in store.cache:
            del store.cache[type_name]
        store.types[type_name] = cls
        return cls


_classes: dict[str, type] = {}


def get_message(type_name: str) -> type:
    """The message class for ``pkg/msg/Type`` on the active backend."""
    cls = _classes.get(type_name)
    if cls is None:
        cls = _classes[type_name] = _lookup(type_name)
    return cls


def _lookup(type_name: str) -> type:
    name = normalize_type_name(type_name)
    if backend.name() == "rclpy":
        return _generated_class(name)
    return _message_class(name)


def _generated_class(name: str) -> type:
    """rosidl's generated Python class for ``pkg/msg/Type`` (the module ``pkg.msg``)."""
    package, kind, type_ = name.split("/")
    try:
        return getattr(importlib.import_module(f"{package}.{kind}"), type_)
    except (AttributeError, ModuleNotFoundError) as exc:
        raise MessageTypeError(f"unknown message type {name!r}: {exc}") from exc


def serialize(msg: Any, type_name: str | None = None) -> bytes:
    """CDR bytes (with the 4-byte encapsulation header) of a message."""
    if not isinstance(msg, Message):
        if backend.name() == "rclpy":
            from rclpy.serialization import serialize_message

            return serialize_message(msg)
        raise TypeError(f"cannot serialize {type(msg).__name__}: not a message")
    name = type_name or msg.__msgtype__
    try:
        return bytes(typestore().serialize_cdr(msg, name))
    except (AttributeError, TypeError, ValueError, OverflowError) as exc:
        raise TypeError(f"cannot serialize {name}: {exc}") from exc


def deserialize(data: bytes | memoryview, type_name: str) -> Any:
    """A message from CDR bytes; raises ValueError naming the type when the bytes do not fit."""
    if backend.name() == "rclpy":
        from rclpy.serialization import deserialize_message

        return deserialize_message(bytes(data), get_message(normalize_type_name(type_name)))
    name = type_name if type_name in _known else normalize_type_name(type_name)
    _message_class(name)
    _known.add(name)
    return _decode_prefix(data, name)[0]  # Fast DDS peers send trailing slack


def _decode_prefix(data: bytes | memoryview, type_name: str,
                   ts: Typestore | None = None) -> tuple[Any, int]:
    """A rosbags message from the front of CDR bytes, and the bytes it took (header included)."""
    ts = ts or typestore()
    raw = memoryview(data)
    if len(raw) < 4 or bytes(raw[:2]) not in (b"\x00\x00", b"\x00\x01"):
        raise ValueError(f"cannot decode {len(raw)} bytes as {type_name}: not CDR")
    msgdef = ts.get_msgdef(type_name)
    func = msgdef.deserialize_cdr_le if raw[1] else msgdef.deserialize_cdr_be
    try:
        msg, pos = func(raw[4:], 0, msgdef.cls, ts)
    except Exception as exc:  # rosbags raises several kinds on garbage
        raise ValueError(f"cannot decode {len(raw)} bytes as {type_name}: {exc}") from exc
    if 4 + pos > len(raw):
        raise ValueError(f"cannot decode {len(raw)} bytes as {type_name}: truncated")
    return msg, 4 + pos


def decode_cdr(data: bytes | memoryview, type_name: str, ts: Typestore | None = None) -> Any:
    """A rosbags-style message (``type_name`` as ``pkg/msg/Type``) from CDR bytes that may carry
    trailing slack.

    rmw_fastrtps hands out serialized messages (raw subscriptions, rclpy's serialize_message)
    sized by its estimate, a few words longer than the message; rosbags' own decoder refuses
    those, so everything that decodes live bytes or bags goes through here.
    """
    return _decode_prefix(data, type_name, ts)[0]


def exact_cdr(data: bytes | memoryview, type_name: str) -> bytes:
    """CDR bytes cut to the message's own length (what rosbag2 readers everywhere accept).
    Bytes that do not decode are returned whole: a recorder keeps what it was given."""
    try:
        end = _decode_prefix(data, type_name)[1]
    except ValueError:
        return bytes(data)
    return bytes(data[:end])


def prepare(type_name: str) -> None:
    """Build a type's class and rosbags' (de)serializers now, not on the first message.

    Generating them takes milliseconds; done inside the first callback it would stall a
    subscriber long enough to overflow a small KEEP_LAST history at high rates.
    """
    if backend.name() == "rclpy":
        return
    cls = _message_class(normalize_type_name(type_name))
    deserialize(serialize(cls(), cls.__msgtype__), cls.__msgtype__)


def message_definition(type_name: str) -> str:
    """The ROS 2 message definition text (for bag connections)."""
    text, _fmt = typestore().generate_msgdef(normalize_type_name(type_name), ros_version=2)
    return text


def type_hash(type_name: str) -> str:
    """``RIHS01_<hex>`` of a type, as ROS 2 Jazzy advertises it in endpoint user data."""
    return typestore().hash_rihs01(normalize_type_name(type_name))


def to_dict(msg: Any) -> Any:
    """A message as plain Python data (for echo, YAML and JSON)."""
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    if dataclasses.is_dataclass(msg):
        return {f.name: to_dict(getattr(msg, f.name)) for f in dataclasses.fields(msg)}
    if hasattr(msg, "get_fields_and_field_types"):
        return {f: to_dict(getattr(msg, f)) for f in msg.get_fields_and_field_types()}
    if isinstance(msg, list | tuple):
        return [to_dict(v) for v in msg]
    if hasattr(msg, "tolist"):
        return msg.tolist()
    return msg


def from_dict(type_name: str, values: dict | None) -> Any:
    """Build a message from nested plain data (``hato topic pub``); unknown fields are errors."""
    cls = get_message(type_name)
    msg = cls()
    _fill(msg, values or {}, normalize_type_name(type_name))
    return msg


def _fill(msg: Any, values: dict, where: str) -> None:
    if not isinstance(values, dict):
        raise ValueError(f"{where}: expected a mapping of field names, got {values!r}")
    fields = msg.get_fields_and_field_types()
    for key, value in values.items():
        if key not in fields:
            raise ValueError(f"{where} has no field {key!r} (fields: {', '.join(fields)})")
        current = getattr(msg, key)
        if hasattr(current, "get_fields_and_field_types") and isinstance(value, dict):
            _fill(current, value, f"{where}.{key}")
        elif isinstance(current, list) and value and isinstance(value, list):
            ftype = fields[key]
            inner = ftype[len("sequence<"):-1].split(",")[0] if ftype.startswith("sequence<") else ""
            if "/" in inner:
                items = []
                for i, v in enumerate(value):
                    item = get_message(inner)()
                    _fill(item, v, f"{where}.{key}[{i}]")
                    items.append(item)
                setattr(msg, key, items)
            else:
                setattr(msg, key, value)
        else:
            try:
                setattr(msg, key, type(current)(value) if isinstance(current, bool | int | float | str) else value)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{where}.{key}: cannot use {value!r}: {exc}") from exc
