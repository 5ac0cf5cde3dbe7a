"""Serial link to one Ability Hand: port lookup, command/reply exchange, health and statistics.

The client never lets a bad reply through: a reply that is short, long, late or fails its checksum
is counted by reason and dropped, and the last good reading stands. A hand that has not answered
for ``unresponsive_after_s`` is reported once, and again when it comes back. When the command
stream goes stale (no new target for ``command_timeout_s``) the hand holds the position it was
last measured at, instead of re-sending the last target forever; the next target resumes it.
"""

from __future__ import annotations

import os
import re
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hato import rig
from hato_drivers.ability_hand import protocol as p

try:  # POSIX serial ports raise termios.error from a few calls when the device is gone
    import termios

    _IO_ERRORS: tuple[type[BaseException], ...] = (OSError, termios.error)
except ImportError:  # pragma: no cover - not POSIX
    _IO_ERRORS = (OSError,)

POLL_S = 0.002  # serial read timeout: how often the reply deadline is checked
_VID_PID = re.compile(r"^([0-9a-fA-F]{4}):([0-9a-fA-F]{4})(?::(.+))?$")


class SerialLike(Protocol):
    """The part of ``serial.Serial`` the client uses (a fake in tests can stand in)."""

    timeout: float | None

    def write(self, data: bytes) -> int | None: ...
    def read(self, size: int = 1) -> bytes: ...
    def reset_input_buffer(self) -> None: ...
    def close(self) -> None: ...

    @property
    def in_waiting(self) -> int: ...


# --- finding the port --------------------------------------------------------------------------


def list_serial_ports() -> list[Any]:
    from serial.tools import list_ports

    return list(list_ports.comports())


def _describe(port: Any) -> str:
    vid = f"{port.vid:04x}:{port.pid:04x}" if getattr(port, "vid", None) is not None else "-"
    return (
        f"{port.device} ({vid}, {getattr(port, 'description', '') or ''}, "
        f"serial {getattr(port, 'serial_number', None) or '-'})"
    )


def resolve_port(spec: str, ports: Iterable[Any] | None = None) -> str:
    """A device path from a path, ``VID:PID[:serial]`` or part of the adapter's name.

    ``/dev/ttyUSB0`` or ``/dev/serial/by-id/...`` are used as given. ``0403:6001`` picks the
    adapter with that USB vendor/product id (``0403:6001:A10K1ABC`` also matches its serial
    number). Any other text matches, case-insensitively, the adapter's description, product,
    manufacturer or serial number. No match, or several, is an error listing what is attached.
    """
    spec = (spec or "").strip()
    if not spec:
        raise ValueError("hand serial port is empty: give a device path, VID:PID or adapter name")
    if spec.startswith("/") or os.path.sep in spec:
        return spec
    candidates = list(list_serial_ports() if ports is None else ports)
    m = _VID_PID.match(spec)
    if m:
        vid, pid, serial_no = int(m.group(1), 16), int(m.group(2), 16), m.group(3)
        found = [
            c
            for c in candidates
            if getattr(c, "vid", None) == vid
            and getattr(c, "pid", None) == pid
            and (serial_no is None or (getattr(c, "serial_number", "") or "") == serial_no)
        ]
    else:
        needle = spec.lower()
        found = [
            c
            for c in candidates
            if any(
                needle in (getattr(c, attr, None) or "").lower()
                for attr in ("description", "product", "manufacturer", "serial_number", "device")
            )
        ]
    attached = "; ".join(_describe(c) for c in candidates) or "no serial ports"
    if not found:
        raise LookupError(f"no serial adapter matches {spec!r}; attached: {attached}")
    if len(found) > 1:
        names = "; ".join(_describe(c) for c in found)
        raise LookupError(f"serial adapter {spec!r} is ambiguous, matches: {names}")
    return found[0].device


def open_serial(path: str, baud: int = p.BAUD_RATE, timeout_s: float = POLL_S) -> SerialLike:
    """Open the port 8N1 at the hand's baud rate, with a clear error when it cannot be opened."""
    import serial

    try:
        return serial.Serial(
            path,
            baudrate=baud,
            bytesize=serial.EIGHTBITS,
            parity=serial.PARITY_NONE,
            stopbits=serial.STOPBITS_ONE,
            timeout=timeout_s,
            write_timeout=0.1,
        )
    except serial.SerialException as e:
        raise RuntimeError(f"cannot open Ability Hand serial port {path!r}: {e}") from e


class HandLinkError(OSError):
    """The serial port itself failed (adapter unplugged, port closed): not a bad reply."""


# --- readings ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class HandReading:
    """One good reply, in hato's convention (rotator positive; its velocity and current signs
    follow)."""

    stamp: float  # clock time at which the reply was complete
    positions_deg: np.ndarray
    velocities_dps: np.ndarray | None
    currents_a: np.ndarray | None
    touch: np.ndarray | None  # 30 uint16, finger-major
    status: int
    sequence: int  # counts good replies, so a consumer can tell a new reading from an old one

    @property
    def positions_rad(self) -> np.ndarray:
        return np.deg2rad(self.positions_deg)

    @property
    def velocities_rad_s(self) -> np.ndarray | None:
        return None if self.velocities_dps is None else np.deg2rad(self.velocities_dps)


@dataclass
class StepResult:
    reading: HandReading | None  # the new good reading, or None if this exchange failed
    error: str | None = None  # why the reply was dropped
    event: str | None = None  # "unresponsive" or "recovered" on a change of health
    command_event: str | None = None  # "stale" (now holding) or "resumed" on a change


@dataclass
class LinkStats:
    sent: int = 0
    good: int = 0
    dropped: Counter = field(default_factory=Counter)  # reason -> count
    stale_holds: int = 0  # times the command stream went stale and the hand held its position

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())


def command_deg_from_rad(positions_rad: Sequence[float]) -> np.ndarray:
    """A hand command in hato's convention (radians of the degree value) to checked degrees."""
    rad = np.asarray(positions_rad, dtype=float)
    if rad.shape != (rig.HAND_DOF,):
        raise ValueError(f"hand command needs {rig.HAND_DOF} positions, got {rad.size}")
    if not np.all(np.isfinite(rad)):
        raise ValueError(f"hand command contains a non-finite position: {rad.tolist()}")
    return np.rad2deg(rad)


def clip_command_deg(deg: np.ndarray) -> np.ndarray:
    """Keep a command inside the rig's range and above the authors' 5 degree floor."""
    return np.clip(np.asarray(deg, float), rig.HAND_COMMAND_FLOOR_DEG, rig.HAND_UPPER_DEG)


def reorder_by_name(side: str, names: Sequence[str], values: Sequence[float]) -> np.ndarray:
    """Values of a JointState in rig order; names may be empty (then rig order is assumed)."""
    values = np.asarray(values, dtype=float)
    expected = rig.hand_joint_names(side)
    if len(names) == 0:
        if values.size != len(expected):
            raise ValueError(f"hand command has {values.size} positions, expected {len(expected)}")
        return values
    if len(names) != values.size:
        raise ValueError(f"hand command has {len(names)} names but {values.size} positions")
    index = {n: i for i, n in enumerate(names)}
    missing = [n for n in expected if n not in index]
    if missing:
        raise ValueError(f"hand command lacks joints {missing} (got {list(names)})")
    return np.array([values[index[n]] for n in expected])


class HandClient:
    """Sends the newest target to one hand and reads its reply, one exchange per :meth:`step`."""

    def __init__(
        self,
        port: SerialLike,
        *,
        address: int = p.DEFAULT_ADDRESS,
        reply_variant: int = 1,
        byte_stuffing: bool = False,
        reply_timeout_s: float = 0.01,
        unresponsive_after_s: float = 0.5,
        initial_target_deg: np.ndarray | None = None,
        command_timeout_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        """``initial_target_deg`` is held until the first target (it never goes stale);
        ``command_timeout_s`` None never declares the command stream stale."""
        if reply_variant not in p.REPLY_LENGTH:
            raise ValueError(f"reply_variant must be 1, 2 or 3, got {reply_variant!r}")
        if not 0 <= address <= 0xFF:
            raise ValueError(f"hand address must be 0..255, got {address!r}")
        if reply_timeout_s <= 0 or unresponsive_after_s <= 0:
            raise ValueError("reply_timeout_s and unresponsive_after_s must be positive")
        if command_timeout_s is not None and not command_timeout_s > 0:
            raise ValueError(f"command_timeout_s must be positive, got {command_timeout_s}")
        self.port = port
        poll = min(POLL_S, reply_timeout_s)
        if getattr(port, "timeout", None) != poll:
            port.timeout = poll
        self.address = address
        self.reply_variant = reply_variant
        self.byte_stuffing = byte_stuffing
        self.reply_timeout_s = reply_timeout_s
        self.unresponsive_after_s = unresponsive_after_s
        self.clock = clock
        self.stats = LinkStats()
        self.last_good: HandReading | None = None
        self.responsive = True
        self._unstuffer = p.Unstuffer()
        self._target_deg: np.ndarray | None = None
        self._since = clock()  # last good reply (or start)
        self.command_timeout_s = command_timeout_s
        self._target_time: float | None = None  # arrival of the newest commanded target
        self.holding = False  # the stream went stale: holding the measured position
        self._resumed = False
        if initial_target_deg is not None:
            self._target_deg = self._checked(initial_target_deg)

    # targets -----------------------------------------------------------------------------------
    @property
    def target_deg(self) -> np.ndarray | None:
        return None if self._target_deg is None else self._target_deg.copy()

    def set_target_deg(self, deg: Sequence[float]) -> np.ndarray:
        """Set the newest target (hato convention); returns the clipped value that will be sent."""
        self._target_deg = self._checked(deg)
        self._target_time = self.clock()
        if self.holding:
            self.holding, self._resumed = False, True
        return self._target_deg.copy()

    @staticmethod
    def _checked(deg: Sequence[float]) -> np.ndarray:
        deg = np.asarray(deg, dtype=float)
        if deg.shape != (rig.HAND_DOF,):
            raise ValueError(f"hand target needs {rig.HAND_DOF} angles, got shape {deg.shape}")
        if not np.all(np.isfinite(deg)):
            raise ValueError(f"hand target contains a non-finite angle: {deg.tolist()}")
        return clip_command_deg(deg)

    def _command_event(self) -> str | None:
        """Go to holding when the commanded stream is stale; report a change once."""
        if self._resumed:
            self._resumed = False
            return "resumed"
        timeout, since = self.command_timeout_s, self._target_time
        if self.holding or timeout is None or since is None or self.clock() - since <= timeout:
            return None
        self.holding = True
        self.stats.stale_holds += 1
        if self.last_good is not None:  # hold where the hand is, not where it was sent
            self._target_deg = clip_command_deg(self.last_good.positions_deg)
        return "stale"

    # one exchange ------------------------------------------------------------------------------
    def command_frame(self) -> bytes | None:
        if self._target_deg is None:
            return None
        frame = p.encode_position_command(
            p.to_hardware_deg(self._target_deg), self.address, self.reply_variant
        )
        return p.stuff(frame) if self.byte_stuffing else frame

    def step(self) -> StepResult:
        """Send the newest target and wait for the reply (no target yet: nothing is sent)."""
        command_event = self._command_event()
        result = self._exchange()
        result.command_event = command_event
        return result

    def _exchange(self) -> StepResult:
        frame = self.command_frame()
        if frame is None:
            self._since = self.clock()  # silence is not the hand's fault before we ask
            return StepResult(None, "no target yet", None)
        try:
            self.port.reset_input_buffer()  # a late reply from an earlier exchange must not count
            self._unstuffer.reset()
            self.port.write(frame)
            self.stats.sent += 1
            raw, why = self._read_reply()
        except _IO_ERRORS as e:
            self.stats.dropped["io"] += 1
            self._health(False)
            raise HandLinkError(f"serial port failed: {e}") from e
        if raw is None:
            return self._drop(why or "timeout")
        try:
            reply = p.parse_reply(raw, self.reply_variant)
        except p.ProtocolError as e:
            return self._drop(e.reason, str(e))
        self.stats.good += 1
        reading = HandReading(
            stamp=self.clock(),
            positions_deg=p.from_hardware_deg(reply.positions_deg_hw),
            velocities_dps=None
            if reply.velocities_dps_hw is None
            else p.flip_rotator(reply.velocities_dps_hw),
            currents_a=None if reply.currents_a is None else p.flip_rotator(reply.currents_a),
            touch=reply.touch,
            status=reply.status,
            sequence=self.stats.good,
        )
        self.last_good = reading
        self._since = reading.stamp
        return StepResult(reading, None, self._health(True))

    def _drop(self, reason: str, detail: str | None = None) -> StepResult:
        self.stats.dropped[reason] += 1
        return StepResult(None, detail or reason, self._health(False))

    def _health(self, ok: bool) -> str | None:
        if ok:
            if not self.responsive:
                self.responsive = True
                return "recovered"
            return None
        if self.responsive and self.clock() - self._since > self.unresponsive_after_s:
            self.responsive = False
            return "unresponsive"
        return None

    def _read_reply(self) -> tuple[bytes | None, str | None]:
        # The port's own timeout stays fixed (set once: changing it reconfigures the tty); the
        # reply deadline is kept here, to within one poll.
        deadline = self.clock() + self.reply_timeout_s
        if not self.byte_stuffing:
            want = p.REPLY_LENGTH[self.reply_variant]
            buf = bytearray()
            while len(buf) < want and self.clock() < deadline:
                chunk = self.port.read(want - len(buf))
                if chunk:
                    buf += chunk
            if not buf:
                return None, "timeout"
            return bytes(buf), None  # a partial reply is named "short" by parse_reply
        while self.clock() < deadline:
            chunk = self.port.read(max(1, self.port.in_waiting))
            if chunk:
                frames = self._unstuffer.feed(chunk)
                if frames:
                    return frames[-1], None
        return None, "timeout"

    def replace_port(self, port: SerialLike) -> None:
        """Continue on a newly opened port (after the old one failed); the old one is closed."""
        try:
            self.port.close()
        except _IO_ERRORS:
            pass
        port.timeout = min(POLL_S, self.reply_timeout_s)
        self.port = port
        self._unstuffer.reset()

    def close(self) -> None:
        self.port.close()
