"""The live view in a real browser: headless Chromium (software WebGL) opens the page served by
``hato up teleop --view`` while the scripted operator moves the arms, and the camera panels must
show the scene and change.

Set HATO_VIEW_SCREENSHOT=docs/viewer.png to keep the last screenshot (the README's picture).
"""

from __future__ import annotations

import base64
import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = [pytest.mark.graph, pytest.mark.slow]

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--enable-unsafe-swiftshader",
                  "--js-flags=--no-wasm-tier-up"]  # no second compile of the viewer's wasm
VIEWPORT = {"width": 1024, "height": 640}
# Rows of the layout (hato.viewer.rerun_log.blueprint) as fractions of the page: the cameras
# take the left 3/5, colour frames below the top bar, depth frames under them.
COLOUR_ROW = (0.0, 0.6, 0.08, 0.36)  # x0, x1, y0, y1
DEPTH_ROW = (0.0, 0.6, 0.44, 0.70)


def _panels(img: np.ndarray, box: tuple[float, float, float, float]) -> list[np.ndarray]:
    h, w = img.shape[:2]
    x0, x1, y0, y1 = box
    row = img[int(y0 * h):int(y1 * h), int(x0 * w):int(x1 * w)]
    return np.array_split(row, 3, axis=1)


def _decode(png: bytes) -> np.ndarray:
    import cv2

    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1].astype(float)


def _coloured(panel: np.ndarray, chroma: float = 10.0) -> float:
    """Share of coloured pixels: the page's own chrome and empty panels are grey (chroma under 5),
    every colour of the depth colour map, its dark far end included, is above 10."""
    return float(((panel.max(axis=2) - panel.min(axis=2)) > chroma).mean())


def _scene(img: np.ndarray) -> bool:
    """The camera panels show frames: each depth panel is mostly colour-mapped (the welcome page
    and empty panels are grey), no colour panel is blank or still loading (nearly uniform)."""
    colour, depth = _panels(img, COLOUR_ROW), _panels(img, DEPTH_ROW)
    return all(_coloured(d) > 0.5 for d in depth) and all(c.std() > 12.0 for c in colour)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _follow(proc: subprocess.Popen, lines: list[str]) -> None:
    """Collect the process's output lines in the background."""
    def run() -> None:
        for line in proc.stdout:
            lines.append(line.rstrip("\n"))

    threading.Thread(target=run, daemon=True).start()


def _wait_for_line(proc: subprocess.Popen, pattern: str, timeout: float, lines: list[str]) -> str:
    deadline = time.monotonic() + timeout
    seen = 0
    while time.monotonic() < deadline and proc.poll() is None:
        for line in lines[seen:]:
            m = re.search(pattern, line)
            if m:
                return m.group(0)
        seen = len(lines)
        time.sleep(0.05)
    raise AssertionError(f"no line matching {pattern!r} within {timeout} s:\n" + "\n".join(lines))


@pytest.fixture
def chromium() -> str:
    if not Path(CHROMIUM).exists():
        pytest.skip("chromium is not installed (scripts/install_system_deps.sh installs it)")
    pytest.importorskip("playwright", reason="playwright (dev extra) drives chromium")
    return CHROMIUM


def _wait_for_camera_frames(timeout: float) -> None:
    """Until the sim publishes camera frames (so the page has something to show at once)."""
    from hato import graph, topics
    from hato.graph.msgs import get_message
    from hato.viewer.viewer_node import best_effort_qos

    graph.init(args=[])
    node = graph.Node("browser_test_probe")
    frames: list[bytes] = []
    node.create_subscription(get_message("sensor_msgs/msg/Image"), topics.camera_color("head"),
                             frames.append, best_effort_qos(), raw=True)
    ex = graph.executors.SingleThreadedExecutor()
    ex.add_node(node)
    try:
        assert graph.spin_until(ex, lambda: bool(frames), timeout), "the sim published no frames"
    finally:
        ex.shutdown()
        node.destroy_node()
        graph.shutdown()


def _reset_sim(seed: int, timeout: float) -> None:
    """Start another episode, so the scene changes whatever the first one had come to (the
    scripted operator may have finished it and left the arms still); returns once the sim
    reports the new episode."""
    from hato import graph, topics
    from hato.graph.msgs import get_message

    reset_type = get_message(topics.spec(topics.SIM_RESET).type)
    graph.init(args=[])
    node = graph.Node("browser_test_reset")
    pub = node.create_publisher(reset_type, topics.SIM_RESET, graph.topic_qos(topics.SIM_RESET))
    seeds: list[int] = []
    node.create_subscription(get_message(topics.spec(topics.SIM_TASK_STATUS).type),
                             topics.SIM_TASK_STATUS, lambda m: seeds.append(int(m.seed)),
                             graph.topic_qos(topics.SIM_TASK_STATUS))
    ex = graph.executors.SingleThreadedExecutor()
    ex.add_node(node)
    try:
        assert graph.spin_until(ex, lambda: pub.get_subscription_count() > 0, timeout), \
            "the sim bridge never subscribed to the reset topic"
        pub.publish(reset_type(task="slippery_handover", seed=seed, init="default"))
        assert graph.spin_until(ex, lambda: seed in seeds, timeout), \
            f"the sim never reported seed {seed} (saw {sorted(set(seeds))})"
    finally:
        ex.shutdown()
        node.destroy_node()
        graph.shutdown()


@pytest.mark.timeout(900)
def test_live_view_renders_cameras(graph_domain, chromium, tmp_path):
    from playwright.sync_api import TimeoutError as PlaywrightTimeout
    from playwright.sync_api import sync_playwright

    web, grpc = _free_port(), _free_port()
    cmd = [sys.executable, "-m", "hato.cli.main", "up", "teleop", "--view", "--view-port",
           str(web), "--view-grpc-port", str(grpc), "-p", "viewer:image_rate_hz:=1.0",
           "-p", "viewer:state_rate_hz:=1.0", "-p", "sim_bridge:camera_hz:=1.0",
           "-p", "sim_bridge:camera_height:=240", "-p", "sim_bridge:camera_width:=320",
           "--duration", "900"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    lines: list[str] = []
    _follow(proc, lines)
    start = time.monotonic()
    stages: dict[str, float] = {}  # seconds from start to each stage, in failure messages

    def reached(stage: str) -> None:
        stages[stage] = round(time.monotonic() - start, 1)
        print(f"{stage} after {stages[stage]} s", flush=True)

    try:
        url = _wait_for_line(proc, r"http://localhost:\d+/\?url=\S+", 60.0, lines)
        assert f":{web}/" in url
        reached("viewer up")
        _wait_for_camera_frames(90.0)
        reached("camera frames")
        with sync_playwright() as pw:
            browser = pw.chromium.launch_persistent_context(  # a fresh, empty profile
                str(tmp_path / "profile"), executable_path=chromium, headless=True,
                args=CHROMIUM_FLAGS, viewport=VIEWPORT,
                # software WebGL draws every pixel on the CPU: at half scale (the same layout)
                # it has a quarter of them, except for the README's picture
                device_scale_factor=1.0 if os.environ.get("HATO_VIEW_SCREENSHOT") else 0.5)
            try:
                page = browser.new_page()
                page.goto(url, wait_until="load", timeout=60_000)
                reached("page loaded")
                cdp = page.context.new_cdp_session(page)

                def shot() -> bytes:
                    # CDP's capture does not wait for web fonts (Playwright's screenshot can hang
                    # on a page whose canvas repaints continuously). A starved renderer can take
                    # minutes for one frame: the capture may wait until the deadline, not longer.
                    stages["shots"] = stages.get("shots", 0) + 1
                    left_ms = max(1000.0, (deadline - time.monotonic()) * 1e3)
                    try:
                        data = cdp.send("Page.captureScreenshot", {"format": "png"},
                                        timeout=left_ms)["data"]
                    except PlaywrightTimeout:
                        raise AssertionError(f"no screenshot before the deadline ({stages})"
                                             ) from None
                    return base64.b64decode(data)

                t0 = time.monotonic()
                # software WebGL on a busy machine is slow (the scene took 100-120 s at a load
                # average of 15-20 on 2 cores, and had not come after 330 s at 25-33); the
                # pytest timeout leaves room for the cleanup
                deadline = t0 + 660.0
                first = shot()
                while not _scene(_decode(first)):
                    if time.monotonic() >= deadline:
                        (tmp_path / "no_scene.png").write_bytes(first)
                        tail = "\n".join(lines[-40:])
                        raise AssertionError(
                            f"the camera panels never showed frames ({stages}); last screenshot "
                            f"{tmp_path / 'no_scene.png'}; the role's last lines:\n{tail}")
                    first = shot()
                reached("scene")
                before = _panels(_decode(first), COLOUR_ROW)
                _reset_sim(1, 60.0)
                reached("reset")
                while True:
                    later = shot()
                    img = _decode(later)
                    after = _panels(img, COLOUR_ROW)
                    change = [float(np.abs(a - b).mean()) for a, b in zip(after, before,
                                                                          strict=True)]
                    if _scene(img) and max(change) > 1.0:
                        print(f"scene after {time.monotonic() - t0:.1f} s, change {change}")
                        break
                    assert time.monotonic() < deadline, \
                        f"camera panels did not change ({change}, {stages})"
            finally:
                browser.close()
        (tmp_path / "viewer.png").write_bytes(later)
        keep = os.environ.get("HATO_VIEW_SCREENSHOT")
        if keep:
            Path(keep).write_bytes(later)
        assert proc.poll() is None, "the role stopped while the page was open:\n" + "\n".join(lines)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
