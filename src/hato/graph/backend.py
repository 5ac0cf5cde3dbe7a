"""Which middleware the graph runtime runs on.

``HATO_GRAPH_BACKEND`` selects it: ``rclpy`` (a ROS 2 install), ``cyclonedds`` (our own runtime on
Eclipse Cyclone DDS, wire-compatible with rmw_cyclonedds_cpp) or ``auto`` (the default: rclpy when
it can be imported, else cyclonedds).
"""

from __future__ import annotations

import importlib.util
import os
from functools import cache

CHOICES = ("auto", "rclpy", "cyclonedds")


@cache
def name() -> str:
    choice = os.environ.get("HATO_GRAPH_BACKEND", "auto").strip().lower() or "auto"
    if choice not in CHOICES:
        raise ValueError(f"HATO_GRAPH_BACKEND must be one of {CHOICES}, got {choice!r}")
    if choice == "auto":
        return "rclpy" if importlib.util.find_spec("rclpy") is not None else "cyclonedds"
    if choice == "rclpy" and importlib.util.find_spec("rclpy") is None:
        raise ModuleNotFoundError(
            "HATO_GRAPH_BACKEND=rclpy but rclpy is not importable: source a ROS 2 Jazzy setup "
            "(e.g. /opt/ros/jazzy/setup.bash) or use HATO_GRAPH_BACKEND=cyclonedds"
        )
    return choice
