"""rosidl_runtime_py.utilities.get_message: 'pkg/msg/Type' -> the generated class."""

from __future__ import annotations

import importlib


def get_message(identifier: str):
    parts = identifier.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or parts[1] != "msg" or not all(parts):
        raise ValueError(f"Expected the full name of a message, got: {identifier}")
    module = importlib.import_module(f"{parts[0]}.msg")
    try:
        return getattr(module, parts[2])
    except AttributeError:
        raise AttributeError(f"The message '{parts[2]}' is not defined in the package "
                             f"'{parts[0]}'") from None
