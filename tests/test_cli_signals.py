"""SIGTERM to a `hato` command that starts node processes stops those processes too."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")


def _children() -> dict[int, list[int]]:
    out: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        out.setdefault(ppid, []).append(int(d.name))
    return out


def _descendants(pid: int) -> set[int]:
    tree, todo, seen = _children(), [pid], set()
    while todo:
        for c in tree.get(todo.pop(), []):
            if c not in seen:
                seen.add(c)
                todo.append(c)
    return seen


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_sigterm_to_hato_collect_stops_its_record_graph(graph_domain, tmp_path):
    cmd = [sys.executable, "-m", "hato.cli.main", "collect", "--task", "slippery_handover",
           "--episodes", "1", "--out", str(tmp_path / "c"), "--camera-height", "48",
           "--camera-width", "64"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=os.environ.copy())
    try:
        deadline = time.monotonic() + 120.0
        nodes: set[int] = set()
        while time.monotonic() < deadline and proc.poll() is None:
            nodes = {p for p in _descendants(proc.pid) if "hato_sim.sim_bridge" in _cmdline(p)}
            if nodes:
                break
            time.sleep(0.1)  # polling /proc for the node to appear, not synchronisation
        assert nodes, "the record graph's sim bridge never started"
        family = _descendants(proc.pid)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(120.0) != 0
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and any(_alive(p) for p in family):
            time.sleep(0.1)
        left = [(p, _cmdline(p)) for p in family if _alive(p)]
        assert not left, f"processes left running after SIGTERM: {left}"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
