"""tests/graph checks hato's own graph runtime. Most of it (arguments, parameters, loggers,
messages, publish/subscribe, the wire format) is the Cyclone DDS runtime's, which rclpy
implements itself: those modules run where that runtime is the backend
(``HATO_GRAPH_BACKEND=cyclonedds``; `make test` runs them so). The rest (node programs,
``hato up``'s supervisor, the CLI) runs on either backend."""

from __future__ import annotations

from pathlib import Path

import pytest

from hato.graph import backend

HERE = Path(__file__).resolve().parent

CYCLONE_RUNTIME_ONLY = {"test_args_params.py", "test_logging.py", "test_msgs.py",
                        "test_pubsub.py", "test_wire.py"}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if backend.name() == "cyclonedds":
        return
    skip = pytest.mark.skip(reason="a test of hato's Cyclone DDS runtime; rclpy is the backend")
    for item in items:
        if item.path.parent == HERE and item.path.name in CYCLONE_RUNTIME_ONLY:
            item.add_marker(skip)
