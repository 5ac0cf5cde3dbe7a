"""Shared fixtures. Graph tests each take their own ROS_DOMAIN_ID so their traffic never mixes
with another test, a parallel test run or a running demo on the same machine."""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HATO_GRAPH_BACKEND", "cyclonedds")
# Nothing in the suite may wait on the network (a model hub, a dataset hub): offline, such a
# wait would hang a test until its timeout instead of failing it.
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
# The inference server's ONNX exports go to a cache of this run's own, not the user's.
os.environ.setdefault("HATO_ONNX_CACHE", tempfile.mkdtemp(prefix="hato-onnx-test-"))

REPO = Path(__file__).resolve().parents[1]
_DOMAINS = range(120, 231)


def _claim_domain() -> tuple[int, int]:
    from hato.collect import claim_domain

    start = os.getpid() % len(_DOMAINS)
    return claim_domain([*_DOMAINS[start:], *_DOMAINS[:start]])


@pytest.fixture
def graph_domain(monkeypatch: pytest.MonkeyPatch) -> Iterator[int]:
    """A ROS domain id of this test's own, set in the environment (children inherit it)."""
    dom, fd = _claim_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(dom))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("PYTHONUNBUFFERED", "1")
    try:
        yield dom
    finally:
        from hato import graph

        if graph.ok():
            graph.shutdown()
        os.close(fd)


@pytest.fixture
def graph_context(graph_domain: int) -> Iterator[int]:
    """An initialised runtime in this process, on the test's own domain."""
    from hato import graph

    graph.init(args=[], domain_id=graph_domain)
    yield graph_domain
    if graph.ok():
        graph.shutdown()


@pytest.fixture
def python() -> str:
    return sys.executable
