"""Shared fixtures. Graph tests each take their own ROS_DOMAIN_ID so their traffic never mixes
with another test, a parallel test run or a running demo on the same machine."""

from __future__ import annotations

import os
import signal
import sys
import tempfile
import time
import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HATO_GRAPH_BACKEND", "cyclonedds")
# Fast DDS (rclpy's RMW) over UDP only: its shared-memory segments, left behind by the nodes a
# test kills, can stall a later graph's discovery.
os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")
# Nothing in the suite may wait on the network (a model hub, a dataset hub): offline, such a
# wait would hang a test until its timeout instead of failing it.
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
# The inference server's ONNX exports go to a cache of this run's own, not the user's.
os.environ.setdefault("HATO_ONNX_CACHE", tempfile.mkdtemp(prefix="hato-onnx-test-"))

# Every process this run starts inherits this mark, so one a test left behind can be found.
_RUN_MARK = "HATO_TEST_RUN"
os.environ.setdefault(_RUN_MARK, f"{os.getpid()}-{time.time_ns()}")
STRAY_GRACE_S = 30.0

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


def _strays() -> list[tuple[int, str]]:
    """Processes of this run, other than pytest itself, still alive (zombies excluded)."""
    mark = f"{_RUN_MARK}={os.environ[_RUN_MARK]}".encode()
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            with open(f"/proc/{entry}/environ", "rb") as f:
                if mark not in f.read().split(b"\0"):
                    continue
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace").strip()
        except OSError:
            continue
        found.append((int(entry), cmd))
    return found


@pytest.fixture(autouse=True)
def _no_process_outlives_its_test(request: pytest.FixtureRequest) -> Iterator[None]:
    """A node or graph a test started and left running would load the machine for the rest
    of the run (and slow every later test): after the test it gets a grace period to exit,
    then is killed, and the test is named in a warning."""
    yield
    if sys.platform != "linux":
        return
    deadline = time.monotonic() + STRAY_GRACE_S
    strays = _strays()
    while strays and time.monotonic() < deadline:
        time.sleep(0.2)  # polling for the processes to end, up to the grace period
        strays = _strays()
    for pid, _cmd in strays:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    if strays:
        names = "; ".join(f"{pid}: {cmd[:160]}" for pid, cmd in strays)
        warnings.warn(f"{request.node.nodeid} left processes running, killed: {names}",
                      stacklevel=1)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Every test that starts a graph (it takes a domain of its own) is a ``graph`` test: `make
    test` runs those again on the other backend."""
    for item in items:
        if {"graph_domain", "graph_context"} & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.graph)
