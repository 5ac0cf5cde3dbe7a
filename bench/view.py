"""Viewer benchmark: what the live view costs the rig.

The record role runs (MuJoCo sim with three 640x480 cameras at 10 Hz, scripted teleop, recorder
recording) on one ROS domain. Phases alternate without and with the viewer node on that domain
(its own process, best-effort subscriptions, default rates); in each phase the teleop latency of
bench/teleop.py (controller sample -> arm command through an arm_ik_controller process, on a
second domain, so that the role's own operator does not mix in) is measured on the same loaded
machine, the recorder records one episode (its message and drop counts are read back from the
bag), and the viewer's CPU share is sampled (percent of one core). ``--browser`` also keeps a
headless Chromium page open on the viewer (its rendering is the browser's cost, not the node's).

Last line: one JSON object with viewer_cpu_percent, teleop_latency_p99_ms_with_view,
teleop_latency_p99_ms_without_view (each the median over rounds of that round's p99; the per
round values, pooled p99s, p50s, recorder drops and recording rates follow).

    python bench/view.py [--rounds 3] [--samples 600] [--browser]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import psutil

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "bench"))
os.environ.setdefault("HATO_GRAPH_BACKEND", "cyclonedds")
os.environ.setdefault("MUJOCO_GL", "egl")

from teleop import bench_latency  # noqa: E402

RIG_DOMAIN, LATENCY_DOMAIN = 93, 94  # outside the test suite's 120-230


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(domain: int) -> dict[str, str]:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                PYTHONUNBUFFERED="1")


def _hato(*args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "hato.cli.main", *args], env=_env(RIG_DOMAIN),
                          capture_output=True, text=True, timeout=timeout, cwd=REPO)


def _wait_output(proc: subprocess.Popen, needle: str, timeout: float) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if needle in line:
            return line.strip()
        if not line and proc.poll() is not None:
            break
    raise RuntimeError(f"no {needle!r} from {proc.args[:4]} within {timeout} s")


def _start_viewer(browser: bool) -> tuple[subprocess.Popen, subprocess.Popen | None, str]:
    web, grpc = _free_port(), _free_port()
    viewer = subprocess.Popen(
        [sys.executable, "-m", "hato.viewer.viewer_node", "--ros-args", "-p",
         f"web_port:={web}", "-p", f"grpc_port:={grpc}"], env=_env(RIG_DOMAIN),
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO)
    url = _wait_output(viewer, "hato view: open", 60.0).split("open ", 1)[1]
    page = None
    if browser:
        chromium = shutil.which("chromium")
        if chromium is None:
            raise RuntimeError("--browser needs chromium (scripts/install_system_deps.sh)")
        page = subprocess.Popen(
            [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
             "--no-first-run", "--disable-background-networking", "--disable-component-update",
             "--disable-sync", "--enable-unsafe-swiftshader", "--remote-debugging-port=0",
             f"--user-data-dir={tempfile.mkdtemp(prefix='hato-view-bench-')}",
             "--window-size=1280,800", url],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return viewer, page, url


def _stop(proc: subprocess.Popen | None) -> None:
    if proc is None or proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _episode_counts(out_dir: Path, before: set[str]) -> dict[str, int]:
    new = sorted(p for p in out_dir.iterdir() if p.is_dir() and p.name not in before)
    if not new:
        return {"messages": 0, "drops": -1, "seconds": 0.0}
    info = _hato("bag", "info", str(new[-1]), "--json", timeout=120)
    data = json.loads(info.stdout)
    drops = (data.get("metadata") or {}).get("drops") or {}
    return {"messages": int(data.get("message_count", 0)), "drops": int(sum(drops.values())),
            "seconds": float(data.get("duration_s", 0.0))}


def _wait_for_recorder(role: subprocess.Popen, timeout: float) -> None:
    """Until the recorder answers (a busy machine may take minutes to start the role)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and role.poll() is None:
        try:
            if _hato("topic", "echo", "/recorder/status", "--once", "--timeout", "5",
                     timeout=60).returncode == 0:
                return
        except subprocess.TimeoutExpired:
            pass
    raise RuntimeError(f"the record role did not come up within {timeout:.0f} s")


def _rate(episodes: list[dict]) -> float:
    seconds = sum(c["seconds"] for c in episodes)
    return round(sum(c["messages"] for c in episodes) / seconds, 1) if seconds else 0.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3, help="without/with pairs")
    ap.add_argument("--samples", type=int, default=600, help="latency samples per phase")
    ap.add_argument("--browser", action="store_true", help="keep a headless Chromium page open")
    args = ap.parse_args()
    out_dir = Path(tempfile.mkdtemp(prefix="hato-view-bench-"))
    role = subprocess.Popen(
        [sys.executable, "-m", "hato.cli.main", "up", "record", "--driver", "sim",
         "--output-dir", str(out_dir), "-p", "recorder:buttons:=", "--duration", "3600"],
        env=_env(RIG_DOMAIN), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=REPO)
    results: dict[str, list] = {"without": [], "with": []}
    cpu: list[float] = []
    recorder: dict[str, list[dict[str, int]]] = {"without": [], "with": []}
    try:
        _wait_for_recorder(role, 300.0)
        for rnd in range(args.rounds):
            for phase in ("without", "with"):
                viewer = page = None
                if phase == "with":
                    viewer, page, url = _start_viewer(args.browser)
                    vproc = psutil.Process(viewer.pid)
                    vproc.cpu_percent()
                    time.sleep(3.0)  # subscriptions matched, first frames drawn
                    vproc.cpu_percent()
                before = {p.name for p in out_dir.iterdir()}
                start = _hato("record", "start")
                if start.returncode != 0:
                    raise RuntimeError(f"record start failed: {start.stderr}")
                t0 = time.monotonic()
                r = bench_latency(args.samples, LATENCY_DOMAIN)
                if isinstance(r, str):
                    raise RuntimeError(r)
                lat, n = r
                if viewer is not None:
                    cpu.append(vproc.cpu_percent())
                stop = _hato("record", "stop")
                if stop.returncode != 0:
                    raise RuntimeError(f"record stop failed: {stop.stderr}")
                _stop(page)
                _stop(viewer)
                time.sleep(2.0)  # the episode is closed in the background
                counts = _episode_counts(out_dir, before)
                recorder[phase].append(counts)
                results[phase].append(lat)
                print(f"round {rnd} {phase:>7} view: latency p50 {np.percentile(lat, 50):.2f} "
                      f"ms, p99 {np.percentile(lat, 99):.2f} ms ({lat.size}/{n} matched, "
                      f"{time.monotonic() - t0:.0f} s); recorder {counts}"
                      + (f"; viewer CPU {cpu[-1]:.1f} %" if phase == "with" else ""),
                      flush=True)
    finally:
        _stop(role)
        shutil.rmtree(out_dir, ignore_errors=True)
    # Per round p99 (and recording rate), then the median over rounds: one burst of load from
    # elsewhere on the machine moves one round, not the result. Pooled p99s are listed too.
    p99 = {k: [float(np.percentile(x, 99)) for x in v] for k, v in results.items()}
    pooled = {k: float(np.percentile(np.concatenate(v), 99)) for k, v in results.items()}
    p50 = {k: float(np.median(np.concatenate(v))) for k, v in results.items()}
    rate = {k: [_rate([c]) for c in v] for k, v in recorder.items()}
    med_with, med_without = float(np.median(p99["with"])), float(np.median(p99["without"]))
    out = {
        "viewer_cpu_percent": round(float(np.median(cpu)), 1),
        "teleop_latency_p99_ms_with_view": round(med_with, 3),
        "teleop_latency_p99_ms_without_view": round(med_without, 3),
        "p99_ratio_with_over_without": round(med_with / med_without, 3),
        "teleop_latency_p50_ms_with_view": round(p50["with"], 3),
        "teleop_latency_p50_ms_without_view": round(p50["without"], 3),
        "teleop_latency_p99_ms_per_round_with_view": [round(x, 2) for x in p99["with"]],
        "teleop_latency_p99_ms_per_round_without_view": [round(x, 2) for x in p99["without"]],
        "teleop_latency_p99_ms_pooled_with_view": round(pooled["with"], 3),
        "teleop_latency_p99_ms_pooled_without_view": round(pooled["without"], 3),
        "viewer_cpu_percent_per_round": [round(c, 1) for c in cpu],
        "recorder_drops_with_view": sum(c["drops"] for c in recorder["with"]),
        "recorder_drops_without_view": sum(c["drops"] for c in recorder["without"]),
        "recorded_msgs_per_s_with_view": round(float(np.median(rate["with"])), 1),
        "recorded_msgs_per_s_without_view": round(float(np.median(rate["without"])), 1),
        "browser_open": bool(args.browser),
    }
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
