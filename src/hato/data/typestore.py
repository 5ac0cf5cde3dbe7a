"""Access to the one message type registry (ROS 2 Jazzy types plus hato_msgs).

Library code asks :func:`get_typestore` so that bags, the recorder and the dataset builder all use
the registry of the graph runtime (``hato.graph.msgs.typestore()``). Only when that runtime is not
importable (a bare checkout, a tool run without middleware) is an equivalent store built here from
the same ``hato_msgs/msg/*.msg`` files, so the definitions and hashes are identical either way.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path
from typing import Any


def _msg_dirs() -> list[Path]:
    here = Path(__file__).resolve()
    candidates = [
        here.parents[3] / "hato_msgs" / "msg",  # source checkout: src/hato/data -> repo root
        Path(sys.prefix) / "share" / "hato_msgs" / "msg",  # ament install
    ]
    return [p for p in candidates if p.is_dir()]


@functools.lru_cache(maxsize=1)
def build_typestore(msg_dir: str | None = None) -> Any:
    """A rosbags Typestore with the Jazzy types and every hato_msgs definition registered."""
    from rosbags.typesys import Stores, get_types_from_msg
    from rosbags.typesys import get_typestore as _rosbags_store

    store = _rosbags_store(Stores.ROS2_JAZZY)
    dirs = [Path(msg_dir)] if msg_dir else _msg_dirs()
    if not dirs:
        raise FileNotFoundError("hato_msgs message definitions (hato_msgs/msg/*.msg) not found")
    types: dict[str, Any] = {}
    for path in sorted(dirs[0].glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"hato_msgs/msg/{path.stem}"))
    store.register(types)
    return store


def get_typestore() -> Any:
    """The graph runtime's type store, or an identical local one when the runtime is absent."""
    try:
        from hato.graph.msgs import typestore  # type: ignore[attr-defined]
    except (ImportError, AttributeError):
        return build_typestore()
    return typestore()
