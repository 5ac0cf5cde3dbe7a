"""Reading the oculus_reader app's controller stream from a Meta Quest.

The app logs one line per frame through Android's logcat, tagged ``wE9ryARX``; its payload is
``r:<16 floats>|l:<16 floats>&<buttons>``, each 16-float block a row-major 4x4 transform of a
controller in the headset frame. This module turns such lines into :class:`QuestFrame` objects
(pure parsing, unit-tested) and runs ``adb logcat`` to get them from a real headset (hardware
path). A malformed line is counted and skipped: a flaky USB cable must never stop teleop.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

TAG = "wE9ryARX"

# Digital buttons the app reports, by controller. A name present in the button text = pressed.
RIGHT_BUTTONS = ("A", "B", "RTr", "RG", "RThU", "RJ")
LEFT_BUTTONS = ("X", "Y", "LTr", "LG", "LThU", "LJ")
# Analog values: name -> number of floats that follow it.
ANALOG = {
    "rightTrig": 1,
    "rightGrip": 1,
    "rightJS": 2,
    "leftTrig": 1,
    "leftGrip": 1,
    "leftJS": 2,
}


class ParseError(ValueError):
    """A line that carries the tag but not a well-formed payload."""


@dataclass
class ControllerState:
    """One controller in one frame: pose in the headset frame and its inputs, in hato's terms."""

    pose: np.ndarray  # 4x4
    trigger: float = 0.0
    grip: float = 0.0
    thumbstick: tuple[float, float] = (0.0, 0.0)
    primary_button: bool = False  # A / X
    secondary_button: bool = False  # B / Y
    thumbstick_pressed: bool = False  # RJ / LJ
    thumb_rest_touched: bool = False  # RThU / LThU
    trigger_pressed: bool = False  # RTr / LTr
    grip_pressed: bool = False  # RG / LG


@dataclass
class QuestFrame:
    """Both controllers of one line; a controller the headset did not track is absent."""

    controllers: dict[str, ControllerState] = field(default_factory=dict)
    stamp_ns: int = 0


def extract_payload(line: str, tag: str = TAG) -> str | None:
    """The payload after ``<tag>:`` in a logcat line, or None for lines of other apps."""
    i = line.find(tag)
    if i < 0:
        return None
    rest = line[i + len(tag):]
    j = rest.find(":")
    if j < 0:
        raise ParseError("tagged line without ':' after the tag")
    return rest[j + 1:].strip()


def _parse_transform(text: str) -> np.ndarray:
    vals = text.split()
    if len(vals) != 16:
        raise ParseError(f"transform has {len(vals)} values, expected 16")
    try:
        m = np.array([float(v) for v in vals], dtype=float).reshape(4, 4)
    except ValueError as e:
        raise ParseError(f"transform value is not a number: {e}") from None
    if not np.all(np.isfinite(m)):
        raise ParseError("transform has non-finite values")
    r = m[:3, :3]
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=1e-3):
        raise ParseError("transform's last row is not 0 0 0 1")
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-2):
        raise ParseError("transform's rotation block is not orthonormal")
    return m


def parse_buttons(text: str) -> dict[str, bool | tuple[float, ...]]:
    """Button text -> {name: bool} for digital buttons and {name: (floats,)} for analog ones.

    Tokens are comma-separated; a bare name is a pressed button, an analog name is followed by
    its value(s) separated by spaces. Buttons not mentioned are False, analog values absent
    stay absent (the caller decides the default). Controller markers ``R``/``L`` are accepted.
    """
    out: dict[str, bool | tuple[float, ...]] = {b: False for b in RIGHT_BUTTONS + LEFT_BUTTONS}
    for raw in text.split(","):
        tok = raw.strip()
        if not tok or tok in ("R", "L"):
            continue
        parts = tok.split()
        name = parts[0]
        if name in ANALOG:
            n = ANALOG[name]
            if len(parts) != n + 1:
                raise ParseError(f"{name} has {len(parts) - 1} values, expected {n}")
            try:
                vals = tuple(float(p) for p in parts[1:])
            except ValueError:
                raise ParseError(f"{name} value is not a number: {tok!r}") from None
            if not all(math.isfinite(v) for v in vals):
                raise ParseError(f"{name} has a non-finite value")
            out[name] = vals
        elif name in out and len(parts) == 1:
            out[name] = True
        else:
            raise ParseError(f"unknown button token {tok!r}")
    return out


def _clip(v: float, lo: float, hi: float) -> float:
    return min(max(v, lo), hi)


def parse_payload(payload: str, stamp_ns: int = 0) -> QuestFrame:
    """A payload ``r:...|l:...&buttons`` -> QuestFrame; raises ParseError on anything malformed."""
    if payload.count("&") != 1:
        raise ParseError("payload needs exactly one '&' between transforms and buttons")
    poses_text, buttons_text = payload.split("&")
    poses: dict[str, np.ndarray] = {}
    for block in poses_text.split("|"):
        block = block.strip()
        if not block:
            continue
        key, sep, values = block.partition(":")
        if not sep or key.strip() not in ("r", "l"):
            raise ParseError(f"transform block must start with 'r:' or 'l:', got {block[:10]!r}")
        side = "right" if key.strip() == "r" else "left"
        if side in poses:
            raise ParseError(f"two transforms for the {side} controller")
        poses[side] = _parse_transform(values)
    if not poses:
        raise ParseError("payload has no controller transform")
    b = parse_buttons(buttons_text)
    frame = QuestFrame(stamp_ns=stamp_ns)
    for side, pose in poses.items():
        p = "right" if side == "right" else "left"
        names = RIGHT_BUTTONS if side == "right" else LEFT_BUTTONS
        trig = b.get(f"{p}Trig", (0.0,))
        grip = b.get(f"{p}Grip", (0.0,))
        js = b.get(f"{p}JS", (0.0, 0.0))
        assert isinstance(trig, tuple) and isinstance(grip, tuple) and isinstance(js, tuple)
        frame.controllers[side] = ControllerState(
            pose=pose,
            trigger=_clip(trig[0], 0.0, 1.0),
            grip=_clip(grip[0], 0.0, 1.0),
            thumbstick=(_clip(js[0], -1.0, 1.0), _clip(js[1], -1.0, 1.0)),
            primary_button=bool(b[names[0]]),
            secondary_button=bool(b[names[1]]),
            trigger_pressed=bool(b[names[2]]),
            grip_pressed=bool(b[names[3]]),
            thumb_rest_touched=bool(b[names[4]]),
            thumbstick_pressed=bool(b[names[5]]),
        )
    return frame


@dataclass
class StreamStats:
    lines: int = 0  # every line read
    frames: int = 0  # well-formed tagged lines
    malformed: int = 0  # tagged lines that failed to parse (skipped)
    overlong: int = 0  # lines longer than the cap, dropped unread
    last_error: str = ""


# A frame line is a few hundred bytes; anything far longer is not one and is dropped.
MAX_LINE_BYTES = 16 * 1024
READ_CHUNK = 64 * 1024


def iter_lines(stream: Any, max_line: int = MAX_LINE_BYTES,
               on_overlong: Callable[[], None] | None = None) -> Iterator[bytes]:
    """The lines of a byte stream, read in chunks of whatever has arrived (never a byte at a
    time: a raw pipe's ``readline`` makes one system call per byte). A line longer than
    ``max_line`` bytes is dropped up to its newline and reported through ``on_overlong``, so a
    runaway line can neither stall the reader nor fill memory."""
    read = getattr(stream, "read1", None) or stream.read
    buf = bytearray()
    skipping = False
    while True:
        data = read(READ_CHUNK)
        if not data:
            break
        start = 0
        while start < len(data):
            nl = data.find(b"\n", start)
            end = len(data) if nl < 0 else nl + 1
            if not skipping:
                buf += data[start:end]
                if len(buf) > max_line + 1:  # + 1: the newline itself
                    buf.clear()
                    skipping = True
                    if on_overlong is not None:
                        on_overlong()
            if nl < 0:
                break
            if not skipping:
                yield bytes(buf)
            buf.clear()
            skipping = False
            start = end
    if buf and not skipping:
        yield bytes(buf)


class LineParser:
    """Feeds logcat lines one by one; keeps counts; never raises on bad input."""

    def __init__(self, tag: str = TAG):
        self.tag = tag
        self.stats = StreamStats()

    def feed(self, line: str | bytes, stamp_ns: int = 0) -> QuestFrame | None:
        self.stats.lines += 1
        try:
            if isinstance(line, bytes):
                line = line.decode("utf-8", errors="replace")
            payload = extract_payload(line, self.tag)
            if payload is None:
                return None
            frame = parse_payload(payload, stamp_ns)
        except (ParseError, ValueError, IndexError) as e:
            self.stats.malformed += 1
            self.stats.last_error = str(e)
            return None
        self.stats.frames += 1
        return frame

    def parse_lines(self, lines: Iterable[str | bytes]) -> Iterator[QuestFrame]:
        for line in lines:
            f = self.feed(line)
            if f is not None:
                yield f


# --- the adb process (hardware path) ------------------------------------------------------------

class AdbMissingError(RuntimeError):
    """adb is not installed or not on PATH."""


def adb_command(adb: str = "adb", device: str = "") -> list[str]:
    """``adb [-s serial] logcat -T 0``: only lines logged from now on.

    ``device`` is a USB serial or ``ip:port`` for a headset over Wi-Fi; empty = the only device.
    """
    cmd = [adb]
    if device:
        cmd += ["-s", device]
    return cmd + ["logcat", "-T", "0"]


def find_adb(adb: str = "adb") -> str:
    path = shutil.which(adb)
    if path is None:
        raise AdbMissingError(
            f"adb executable {adb!r} not found: install Android platform-tools "
            "(Debian: apt-get install adb) or set the adb_path parameter"
        )
    return path


PopenFactory = Callable[[list[str]], subprocess.Popen]


def _default_popen(cmd: list[str]) -> subprocess.Popen:
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, bufsize=0)


class AdbSource:
    """Runs ``adb logcat`` in a thread and hands each parsed frame to ``on_frame``.

    HARDWARE PATH: with a real headset this needs adb and a device. When the stream ends (cable
    pulled, headset asleep) the loss is reported through ``on_status`` and, for ``ip:port``
    devices, ``adb connect`` is retried before logcat is restarted after ``retry_s``. Tests drive
    it with a fake process (``popen``) that yields canned lines.
    """

    def __init__(
        self,
        on_frame: Callable[[QuestFrame], None],
        device: str = "",
        adb: str = "adb",
        retry_s: float = 1.0,
        on_status: Callable[[str], None] | None = None,
        popen: PopenFactory | None = None,
        clock_ns: Callable[[], int] = time.monotonic_ns,
    ):
        self.on_frame = on_frame
        self.device = device
        self.retry_s = retry_s
        self.on_status = on_status or (lambda _m: None)
        self.parser = LineParser()
        self.clock_ns = clock_ns
        self.connects = 0
        self.losses = 0
        self._popen = popen or _default_popen
        self._adb = adb if popen is not None else find_adb(adb)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._proc: subprocess.Popen | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="adb-logcat", daemon=True)
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        proc = self._proc
        if proc is not None and proc.poll() is None:
            proc.terminate()
        if self._thread is not None:
            self._thread.join(timeout)

    def _connect_wifi(self) -> None:
        if ":" in self.device and self._popen is _default_popen:
            subprocess.run([self._adb, "connect", self.device], capture_output=True, timeout=5.0)

    def run_once(self) -> None:
        """One logcat session: read until the stream ends or stop() is called."""
        self._connect_wifi()
        self._proc = self._popen(adb_command(self._adb, self.device))
        self.connects += 1
        self.on_status(f"reading {' '.join(adb_command(self._adb, self.device))}")
        stream = self._proc.stdout
        assert stream is not None
        for line in iter_lines(stream, on_overlong=self._overlong):
            if self._stop.is_set():
                break
            frame = self.parser.feed(line, self.clock_ns())
            if frame is not None:
                self.on_frame(frame)
        if self._proc.poll() is None:
            self._proc.terminate()
        self._proc.wait(timeout=2.0)

    def _overlong(self) -> None:
        self.parser.stats.overlong += 1
        self.on_status(f"dropped a logcat line longer than {MAX_LINE_BYTES} bytes")

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.run_once()
            except (OSError, subprocess.SubprocessError) as e:
                self.on_status(f"adb failed: {e}")
            if self._stop.is_set():
                break
            self.losses += 1
            self.on_status(
                f"Quest stream lost (device {self.device or 'default'}); retrying in "
                f"{self.retry_s:.1f} s"
            )
            self._stop.wait(self.retry_s)


def format_payload(
    frame: QuestFrame, decimals: int = 6
) -> str:
    """The inverse of :func:`parse_payload` (for replaying and for tests of the reader)."""
    blocks = []
    for side, key in (("right", "r"), ("left", "l")):
        c = frame.controllers.get(side)
        if c is None:
            continue
        blocks.append(f"{key}:" + " ".join(f"{v:.{decimals}f}" for v in c.pose.reshape(-1)))
    tokens: list[str] = []
    for side, p, names in (("right", "right", RIGHT_BUTTONS), ("left", "left", LEFT_BUTTONS)):
        c = frame.controllers.get(side)
        if c is None:
            continue
        tokens.append("R" if side == "right" else "L")
        flags = (c.primary_button, c.secondary_button, c.trigger_pressed, c.grip_pressed,
                 c.thumb_rest_touched, c.thumbstick_pressed)
        tokens += [n for n, f in zip(names, flags, strict=True) if f]
        tokens.append(f"{p}JS {c.thumbstick[0]:.4f} {c.thumbstick[1]:.4f}")
        tokens.append(f"{p}Grip {c.grip:.4f}")
        tokens.append(f"{p}Trig {c.trigger:.4f}")
    return "|".join(blocks) + "&" + ",".join(tokens)
