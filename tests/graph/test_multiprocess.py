"""Separate processes on DDS: messages, parameters from the command line and a YAML file, the
hato CLI (node list, topic list/echo/pub/hz) and the `hato up` supervisor."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from hato import graph, roles
from hato.graph.msgs import get_message

RELAY = str(Path(__file__).with_name("relay_node.py"))
String = get_message("std_msgs/msg/String")
pytestmark = pytest.mark.graph


def _start(*ros_args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, RELAY, "--ros-args", *ros_args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=os.environ.copy())


def _stop(p: subprocess.Popen) -> int:
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
        try:
            return p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
    return p.wait()


def _hato(*args: str, timeout: float = 30) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hato.cli.main", *args], capture_output=True,
                          text=True, timeout=timeout, env=os.environ.copy())


def _child_env() -> dict[str, str]:
    """The environment of a child that imports the ``tests`` package: the repo root put first on
    the path, the rest of it kept (so a checkout's own packages stay the ones imported)."""
    root = str(Path(__file__).resolve().parents[2])
    rest = os.environ.get("PYTHONPATH", "")
    return {**os.environ, "PYTHONPATH": root + (os.pathsep + rest if rest else "")}


_TEST_ARGS = ("a = argparse.Namespace(role='test', params_file=None, param=None, duration=None,\n"
              "                       restart=False, max_restarts=0)\n")


def _supervisor_stopped_by_sigterm(tmp_path: Path, specs: str, children: str) -> Path:
    """A script that runs ``hato up``'s Supervisor over ``specs`` (source assigning ``specs``)
    until SIGTERM, then stops it and prints ``children`` (an expression over ``sup``)."""
    script = tmp_path / "sup.py"
    script.write_text(
        "import argparse, signal, sys\n"
        "from hato import roles\nfrom hato.cli import up\n" + specs + _TEST_ARGS +
        "sup = up.Supervisor(specs, a)\n"
        "def term(*_):\n    raise KeyboardInterrupt\n"
        "signal.signal(signal.SIGTERM, term)\n"
        "try:\n    sup.start(); sys.exit(sup.watch())\n"
        "except KeyboardInterrupt:\n"
        "    code = sup.stop(0)\n"
        f"    print('children', {children}, flush=True)\n"
        "    sys.exit(code)\n")
    return script


def test_two_processes_exchange_messages_and_take_parameters(graph_domain, tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("relay:\n  ros__parameters:\n    rate: 50.0\n    label: from_file\n")
    child = _start("--params-file", str(f), "-p", "gains:=[0.5, 4.0]")
    try:
        params = json.loads(child.stdout.readline())
        assert params == {"rate": 50.0, "label": "from_file", "gains": [0.5, 4.0]}
        graph.init(args=[], domain_id=graph_domain)
        node = graph.Node("tester")
        got = []
        node.create_subscription(String, "/pong", lambda m: got.append(m.data), 10)
        pub = node.create_publisher(String, "/ping", 10)
        ex = graph.executors.SingleThreadedExecutor()
        ex.add_node(node)
        assert graph.spin_until(ex, lambda: pub.get_subscription_count() > 0 and
                                node.count_publishers("/pong") > 0, 10.0)
        for word in ("a", "b", "c"):
            m = String()
            m.data = word
            pub.publish(m)
        assert graph.spin_until(ex, lambda: len(got) == 3, 10.0)
        assert got == ["A", "B", "C"]
        ex.shutdown()
    finally:
        assert _stop(child) == 0  # Ctrl-C is a clean exit


def test_bad_parameter_fails_fast_with_a_named_error(graph_domain):
    child = _start("-p", "rate:=fast")
    _out, err = child.communicate(timeout=20)
    assert child.returncode == 2
    assert err.startswith("[FATAL] Relay:") and "'rate'" in err and "'fast'" in err, err
    if graph.backend.name() == "cyclonedds":  # rclpy words it its own way
        assert "parameter 'rate' is declared double but was given 'fast'" in err
    assert "Traceback" not in err


def test_cli_sees_and_talks_to_a_running_node(graph_domain):
    child = _start("-r", "__node:=relay_one")
    try:
        child.stdout.readline()
        nodes = _hato("node", "list").stdout.split()
        assert "/relay_one" in nodes
        listing = _hato("topic", "list", "-t").stdout
        assert "/ping [std_msgs/msg/String]" in listing and "/pong [std_msgs/msg/String]" in listing
        echo = subprocess.Popen([sys.executable, "-m", "hato.cli.main", "topic", "echo", "/pong",
                                 "--once", "--timeout", "60"], stdout=subprocess.PIPE, text=True,
                                env=os.environ.copy())
        # ping until the echo process (discovering /pong and subscribing meanwhile) has a pong
        deadline = time.monotonic() + 60
        pubs = []
        while echo.poll() is None and time.monotonic() < deadline:
            pubs.append(_hato("topic", "pub", "/ping", "std_msgs/msg/String", "{data: hello}",
                              "-t", "3", "-r", "5", "-w", "1"))
        assert pubs and pubs[0].returncode == 0 and "publishing #1" in pubs[0].stdout
        out, _ = echo.communicate(timeout=30)
        assert "data: HELLO" in out and "---" in out
        info = _hato("node", "info", "/relay_one").stdout
        assert "/ping: std_msgs/msg/String" in info
    finally:
        _stop(child)


def test_topic_hz_reports_the_rate(graph_domain):
    pub = subprocess.Popen([sys.executable, "-m", "hato.cli.main", "topic", "pub", "/beat",
                            "std_msgs/msg/String", "{data: x}", "-r", "20"],
                           stdout=subprocess.DEVNULL, env=os.environ.copy())
    try:
        out = _hato("topic", "hz", "/beat", "std_msgs/msg/String", "--duration", "3.5").stdout
        rates = [float(line.split(":")[1]) for line in out.splitlines()
                 if line.startswith("average rate")]
        # the publisher aims at 20 Hz; a busy machine may deliver fewer (speed is for the
        # benchmarks), never more
        assert rates and 2.0 < rates[-1] < 23.0, out
    finally:
        _stop(pub)


def test_up_supervisor_reports_a_dying_node_and_stops_the_rest(graph_domain, tmp_path):
    from hato import roles
    from hato.cli import up

    specs = [roles.NodeSpec("keeper", "tests.graph.relay_node"),
             roles.NodeSpec("dier", "tests.graph.relay_node", {"die_after": 1.5})]
    script = tmp_path / "sup.py"
    script.write_text(
        "import argparse, sys\n"
        "from hato import roles\nfrom hato.cli import up\n"
        f"specs = {[(s.name, s.module, s.params) for s in specs]!r}\n"
        "specs = [roles.NodeSpec(*s) for s in specs]\n"
        + _TEST_ARGS +
        "sup = up.Supervisor(specs, a)\nsup.start()\nsys.exit(sup.watch())\n")
    env = _child_env()
    t0 = time.monotonic()
    res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         timeout=60, env=env)
    assert res.returncode == 3, res.stderr
    assert "node dier exited with code 3" in res.stderr
    assert "all nodes stopped" in res.stdout
    assert time.monotonic() - t0 < 20
    assert up.GRACE_SEC <= 5


def test_up_stops_every_child_on_sigterm(graph_domain, tmp_path):
    script = _supervisor_stopped_by_sigterm(
        tmp_path,
        "specs = [roles.NodeSpec('r1', 'tests.graph.slow_close_node', {'close_s': 0.0}),\n"
        "         roles.NodeSpec('r2', 'tests.graph.slow_close_node', {'close_s': 0.0})]\n",
        "[p.poll() for p in sup.procs.values()]")
    env = _child_env()
    p = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True, env=env)
    lines: list[str] = []
    both_up = threading.Event()

    def read() -> None:  # each node prints "up" once its executor spins
        for line in p.stdout:
            lines.append(line)
            if sum(x.strip() == "up" for x in lines) >= 2:
                both_up.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert both_up.wait(60), f"the nodes did not come up: {lines}"
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=30) == 0
    finally:
        if p.poll() is None:
            p.kill()
    reader.join(timeout=10)
    # both exited cleanly on SIGTERM, none killed (a kill after the grace period shows here)
    assert any("children [0, 0]" in x for x in lines), "".join(lines)


def test_a_sigterm_inside_exec_code_still_exits_cleanly(graph_domain):
    """A SIGTERM that interrupts code run by exec() (dataclasses, lazy imports): CPython 3.11
    ends a process with SIGINT (-2, no traceback) after a plain KeyboardInterrupt left such code,
    even a caught one; the node's stop exception is a subclass, so it exits 0."""
    env = _child_env()
    for _ in range(2):
        r = subprocess.run([sys.executable, "-m", "tests.graph.slow_close_node", "--ros-args",
                            "-p", "sigterm_in_exec:=true", "-p", "close_s:=0.0"],
                           capture_output=True, text=True, env=env, timeout=120)
        assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
        assert "Traceback" not in r.stderr and "did not interrupt" not in r.stderr


def test_up_stops_nodes_cleanly_at_any_moment_of_their_start(graph_domain, tmp_path):
    """SIGTERM at once after start, several times, no waiting: a node still in its interpreter
    start or imports, in its construction or spinning exits 0 every time."""
    script = tmp_path / "sup.py"
    script.write_text(
        "import argparse, sys\n"
        "from hato import roles\nfrom hato.cli import up\n"
        + _TEST_ARGS +
        "codes = []\n"
        "for round in range(3):\n"
        "    specs = [roles.NodeSpec(f'n{i}', 'tests.graph.slow_close_node', {'close_s': 0.0})\n"
        "             for i in range(3)]\n"
        "    sup = up.Supervisor(specs, a)\n"
        "    sup.start()\n"
        "    sup.stop(0)\n"
        "    codes += [p.poll() for p in sup.procs.values()]\n"
        "print('codes', codes, flush=True)\n")
    env = _child_env()
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env,
                       timeout=240)
    assert r.returncode == 0, r.stderr[-3000:]
    line = next(x for x in r.stdout.splitlines() if x.startswith("codes"))
    assert line == "codes " + str([0] * 9), (line, r.stderr[-3000:])
    assert "killing it" not in r.stderr  # none needed the SIGKILL after the grace time


def _lines_until(p, want, timeout=60.0):
    """Read p's stdout on a thread; return (lines, event set once ``want(lines)`` holds)."""
    lines: list[str] = []
    done = threading.Event()

    def read() -> None:
        for line in p.stdout:
            lines.append(line)
            if want(lines):
                done.set()

    threading.Thread(target=read, daemon=True).start()
    return lines, done


def test_a_node_finishing_its_cleanup_ignores_a_second_sigterm(graph_domain):
    env = _child_env()
    p = subprocess.Popen([sys.executable, "-m", "tests.graph.slow_close_node", "--ros-args",
                          "-p", "close_s:=1.0"], stdout=subprocess.PIPE, text=True, env=env)
    try:
        lines, up = _lines_until(p, lambda ls: any("up" in x for x in ls))
        assert up.wait(60)
        p.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 30
        while not any("closing" in x for x in lines) and time.monotonic() < deadline:
            time.sleep(0.01)
        p.send_signal(signal.SIGTERM)  # e.g. a process group's, while the node cleans up
        assert p.wait(timeout=60) == 0
    finally:
        if p.poll() is None:
            p.kill()
    deadline = time.monotonic() + 10
    while not any("closed" in x for x in lines) and time.monotonic() < deadline:
        time.sleep(0.01)
    assert any("closed" in x for x in lines), lines


def test_up_waits_for_each_node_for_its_own_grace_time(graph_domain, tmp_path):
    script = _supervisor_stopped_by_sigterm(
        tmp_path,
        "specs = [roles.NodeSpec('patient', 'tests.graph.slow_close_node', {'close_s': 2.0},\n"
        "                        stop_grace_s=120.0),\n"
        "         roles.NodeSpec('hasty', 'tests.graph.slow_close_node', {'close_s': 60.0},\n"
        "                        stop_grace_s=1.0)]\n",
        "{n: p.poll() for n, p in sup.procs.items()}")
    env = _child_env()
    p = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, env=env)
    try:
        lines, both_up = _lines_until(p, lambda ls: sum(x.strip() == "up" for x in ls) >= 2)
        assert both_up.wait(60), lines
        p.send_signal(signal.SIGTERM)
        assert p.wait(timeout=180) == 0
    finally:
        if p.poll() is None:
            p.kill()
    deadline = time.monotonic() + 10
    while not any("children" in x for x in lines) and time.monotonic() < deadline:
        time.sleep(0.01)
    text = "".join(lines)
    # the patient node finished its 2 s cleanup (longer than the hasty one's grace) and exited
    # cleanly; the hasty one was killed once its 1 s grace was over
    assert "'patient': 0" in text and "'hasty': -9" in text, text
    assert "hasty did not stop within 1 s" in text


def test_a_launched_node_program_stops_cleanly_at_once(graph_domain):
    """What every launcher (hato up, hato eval, the graph episodes, the benchmarks) starts:
    ``popen_held(spec.program(...))``; a SIGTERM right after the start exits 0, never -15."""
    from hato.stop_signals import popen_held

    env = _child_env()
    spec = roles.NodeSpec("n", "tests.graph.slow_close_node", {"close_s": 0.0})
    codes = []
    for _ in range(3):
        p = popen_held(spec.program(sys.executable), env=env, stderr=subprocess.PIPE, text=True)
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=120)
        codes.append((p.returncode, err[-500:]))
    assert [c for c, _ in codes] == [0, 0, 0], codes


def test_a_stop_during_a_start_is_raised_only_once_the_launcher_has_the_process(monkeypatch):
    """A SIGTERM that reaches a launcher while it starts a node is held back until ``keep`` has
    recorded the process, so the launcher's stop finds it (raised before the caller's assignment,
    it left a node running that no one knew of: a quest_reader outlived ``hato collect``)."""
    from hato import stop_signals

    started: list[object] = []

    class SignalledStart:  # a Popen during whose start the launcher is told to stop
        def __init__(self, cmd, **kwargs) -> None:
            signal.pthread_kill(threading.main_thread().ident, signal.SIGTERM)
            started.append(self)

    monkeypatch.setattr(stop_signals.subprocess, "Popen", SignalledStart)
    old = {s: signal.getsignal(s) for s in stop_signals.STOP_SIGNALS}
    kept: list[object] = []
    try:
        stop_signals.install_stop_handlers()
        with pytest.raises(stop_signals.Terminated):
            stop_signals.popen_held(["node"], keep=kept.append)
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    assert len(started) == 1 and kept == started


def test_the_graph_episode_starts_its_nodes_as_node_programs():
    from hato_teleop.graph_episode import node_commands

    cmds = node_commands("slippery_handover", 0)
    assert cmds and all(cmd[1:3] == ["-m", "hato.node_program"] for _, cmd in cmds), cmds
