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
STOP_WAIT = 120.0  # a worker's whole stop, sim and recorder included, on a busy machine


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


def _wait_for(proc: subprocess.Popen, module: str, timeout: float = 120.0) -> set[int]:
    """The pids of ``proc``'s descendants running ``module``, once there is one."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        found = {p for p in _descendants(proc.pid) if module in _cmdline(p)}
        if found:
            return found
        time.sleep(0.1)  # polling /proc for the node to appear, not synchronisation
    raise AssertionError(f"{module} never started (exit status {proc.poll()})")


def _assert_all_end(family: set[int], what: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(_alive(p) for p in family):
        time.sleep(0.1)  # polling /proc for the processes to end
    left = [(p, _cmdline(p)) for p in family if _alive(p)]
    assert not left, f"processes left running after {what}: {left}"


def test_a_collect_worker_stops_its_graph_on_ctrl_c_and_sigterm_together(graph_domain,
                                                                          tmp_path):
    """A Ctrl-C reaches a worker and its parent together, and the parent then sends SIGTERM:
    the second stop must not cut the first one's shutdown of the record graph short."""
    out = tmp_path / "c"
    (out / "logs").mkdir(parents=True)
    cmd = [sys.executable, "-m", "hato.collect", "--worker", "0", "--task", "slippery_handover",
           "--seeds", "0", "--out", str(out), "--camera-height", "48", "--camera-width", "64"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            env=os.environ.copy())
    def log() -> str:
        return "".join(p.read_text(errors="replace") for p in (out / "logs").glob("*.log"))

    try:
        deadline = time.monotonic() + 180.0
        while "phase lift" not in log():  # mid-episode: the recorder has a bag open
            assert time.monotonic() < deadline and proc.poll() is None, log()[-3000:]
            time.sleep(0.2)  # polling the graph's log, not synchronisation
        family = _descendants(proc.pid)
        assert len([p for p in family if "hato.node_program" in _cmdline(p)]) >= 7, family
        proc.send_signal(signal.SIGINT)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(STOP_WAIT) != 0
        _assert_all_end(family, f"SIGINT + SIGTERM (graph log: {log()[-3000:]})")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_record_graph_sweeps_what_its_launcher_left_behind(tmp_path):
    """A node that outlives ``hato up`` (here: a child that ignores SIGTERM, of a launcher that
    exits on it) is killed with the record graph's process group."""
    from hato.collect import RecordGraph

    script = ("import signal, subprocess, sys, time\n"
              "subprocess.Popen([sys.executable, '-c', 'import signal, time; "
              "signal.signal(signal.SIGTERM, signal.SIG_IGN); print(1, flush=True); "
              "time.sleep(600)'])\n"
              "print('started', flush=True)\n"
              "time.sleep(600)\n")
    g = RecordGraph("slippery_handover", "default", tmp_path, tmp_path / "graph.log")
    g.cmd = [sys.executable, "-c", script]
    with g:
        deadline = time.monotonic() + 60.0
        family: set[int] = set()
        while time.monotonic() < deadline and len(family) < 1:
            family = _descendants(g.proc.pid)
            time.sleep(0.05)  # polling /proc for the child to appear
        assert family, "the launcher's child never started"
        family.add(g.proc.pid)
    _assert_all_end(family, "the record graph's exit", timeout=10.0)


def test_hato_up_with_exit_with_parent_stops_when_its_launcher_is_killed(graph_domain):
    """``hato collect`` starts its record graphs so: a launcher killed by SIGKILL (no chance to
    stop anything) leaves no graph behind."""
    launcher = ("import subprocess, sys, time\n"
                "subprocess.Popen([sys.executable, '-m', 'hato.cli.main', 'up', 'sim', "
                "'--no-cameras', '--exit-with-parent'])\n"
                "time.sleep(600)\n")
    proc = subprocess.Popen([sys.executable, "-c", launcher], env=os.environ.copy())
    try:
        _wait_for(proc, "hato_sim.sim_bridge")
        family = _descendants(proc.pid)
        proc.kill()
        proc.wait()
        _assert_all_end(family, "its launcher's SIGKILL")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
