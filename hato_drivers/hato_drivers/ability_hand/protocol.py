"""The Psyonic Ability Hand serial protocol: position command frames, replies, touch, byte stuffing.

Pure byte-level code with no I/O, so that every detail of the wire format (scaling, checksums,
the 12-bit touch packing, the thumb rotator's sign) is unit-tested without a hand.

Conventions: everything named ``*_hw`` is in the hardware's own sign convention (thumb rotator
negative when rotated); the rest of hato uses the rotator as a positive angle (``hato.rig``), and
:func:`to_hardware_deg` / :func:`from_hardware_deg` are the only place the sign is flipped.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from hato import rig

BAUD_RATE = 460800
DEFAULT_ADDRESS = 0x50
N_JOINTS = rig.HAND_DOF  # index, middle, ring, pinky, thumb flexor, thumb rotator
N_TOUCH = rig.TOUCH_PER_HAND  # 30, finger-major
THUMB_ROTATOR = rig.HAND_JOINTS.index("thumb_rotator")

# Position mode; the low bits choose which reply the hand sends back.
POSITION_MODE_BYTE = {1: 0x10, 2: 0x11, 3: 0x12}
REPLY_VARIANT_OF_MODE = {v: k for k, v in POSITION_MODE_BYTE.items()}
COMMAND_LENGTH = 15  # address, mode, 6 x int16, checksum
# Variants 1 and 2: header, 6 x (position, current|velocity), 45 bytes of touch, status, checksum.
# Variant 3: header, 6 x (position, current), 6 x velocity, status, checksum (no touch).
REPLY_LENGTH = {1: 72, 2: 72, 3: 39}
TOUCH_BYTES = N_TOUCH * 12 // 8  # 45

# Scaling of the int16 fields (Psyonic's interface control document).
POSITION_FULL_SCALE_DEG = rig.HAND_PROTOCOL_FULL_SCALE_DEG  # 150 deg <-> 32767
INT16_LIMIT = 32767
VELOCITY_FULL_SCALE_DPS = 3000.0  # velocity replies carry a further factor of 4
CURRENT_COUNTS_PER_AMP = 620.606079

# PPP-style byte stuffing (optional, enabled in the hand's settings).
FRAME_BYTE = 0x7E
ESCAPE_BYTE = 0x7D
ESCAPE_XOR = 0x20


class ProtocolError(ValueError):
    """A frame that must not be used; the message says what is wrong, ``reason`` names the kind
    ("short", "long", "misaligned", "checksum", "mode") so that drops can be counted by cause."""

    def __init__(self, message: str, reason: str = "invalid") -> None:
        super().__init__(message)
        self.reason = reason


def checksum(data: bytes | bytearray) -> int:
    """The byte that makes the frame's byte sum 0 modulo 256."""
    return (-sum(data)) & 0xFF


def frame_sum_ok(frame: bytes | bytearray) -> bool:
    return sum(frame) & 0xFF == 0


def flip_rotator(values: np.ndarray) -> np.ndarray:
    """Negate the thumb rotator's entry: the hand's sign convention <-> hato's (both ways)."""
    out = np.array(values, dtype=float, copy=True)
    out[THUMB_ROTATOR] = -out[THUMB_ROTATOR]
    return out


def to_hardware_deg(deg: np.ndarray) -> np.ndarray:
    """hato convention (rotator positive) to the hand's (rotator negative)."""
    return flip_rotator(deg)


def from_hardware_deg(deg_hw: np.ndarray) -> np.ndarray:
    """The hand's convention (rotator negative) to hato's (rotator positive)."""
    return flip_rotator(deg_hw)


def _check_variant(reply_variant: int) -> int:
    if reply_variant not in POSITION_MODE_BYTE:
        raise ValueError(f"reply_variant must be 1, 2 or 3, got {reply_variant!r}")
    return reply_variant


def _check_address(address: int) -> int:
    if not 0 <= int(address) <= 0xFF:
        raise ValueError(f"hand address must be one byte (0..255), got {address!r}")
    return int(address)


def deg_to_counts(deg_hw: float) -> int:
    """Degrees to the int16 position field, saturated at the protocol's +-150 degrees."""
    counts = int(round(float(deg_hw) * INT16_LIMIT / POSITION_FULL_SCALE_DEG))
    return max(-INT16_LIMIT, min(INT16_LIMIT, counts))


def counts_to_deg(counts: int | np.ndarray) -> np.ndarray:
    return np.asarray(counts, dtype=float) * POSITION_FULL_SCALE_DEG / INT16_LIMIT


def encode_position_command(
    deg_hw: np.ndarray, address: int = DEFAULT_ADDRESS, reply_variant: int = 1
) -> bytes:
    """A position command frame (unstuffed) for six joint angles in the hardware convention.

    Raises ValueError for a wrong number of joints or a non-finite angle, so that nothing
    malformed can reach the wire.
    """
    deg_hw = np.asarray(deg_hw, dtype=float)
    if deg_hw.shape != (N_JOINTS,):
        raise ValueError(f"a hand command needs {N_JOINTS} joint angles, got shape {deg_hw.shape}")
    if not np.all(np.isfinite(deg_hw)):
        raise ValueError(f"hand command contains a non-finite angle: {deg_hw.tolist()}")
    body = bytes([_check_address(address), POSITION_MODE_BYTE[_check_variant(reply_variant)]])
    body += struct.pack("<6h", *(deg_to_counts(d) for d in deg_hw))
    return body + bytes([checksum(body)])


@dataclass(frozen=True)
class PositionCommand:
    address: int
    reply_variant: int
    deg_hw: np.ndarray


def decode_position_command(frame: bytes | bytearray) -> PositionCommand:
    """Parse a position command frame (what a hand, or the simulated hand, receives)."""
    frame = bytes(frame)
    if len(frame) != COMMAND_LENGTH:
        raise ProtocolError(
            f"position command must be {COMMAND_LENGTH} bytes, got {len(frame)}",
            "short" if len(frame) < COMMAND_LENGTH else "long",
        )
    if not frame_sum_ok(frame):
        raise ProtocolError(
            f"position command checksum mismatch (byte sum {sum(frame) & 0xFF:#04x})", "checksum"
        )
    mode = frame[1]
    if mode not in REPLY_VARIANT_OF_MODE:
        raise ProtocolError(f"not a position command: mode byte {mode:#04x}", "mode")
    counts = struct.unpack_from("<6h", frame, 2)
    return PositionCommand(frame[0], REPLY_VARIANT_OF_MODE[mode], counts_to_deg(counts))


def pack_touch(values: np.ndarray) -> bytes:
    """30 12-bit touch values into 45 bytes: each pair (v0, v1) -> 3 bytes, low nibbles first."""
    v = np.asarray(values)
    if v.shape != (N_TOUCH,):
        raise ValueError(f"touch needs {N_TOUCH} values, got shape {v.shape}")
    if np.any(v < 0) or np.any(v > rig.TOUCH_MAX):
        raise ValueError(f"touch values must be 0..{rig.TOUCH_MAX}")
    out = bytearray()
    for i in range(0, N_TOUCH, 2):
        v0, v1 = int(v[i]), int(v[i + 1])
        out += bytes([v0 & 0xFF, ((v0 >> 8) & 0x0F) | ((v1 & 0x0F) << 4), (v1 >> 4) & 0xFF])
    return bytes(out)


def unpack_touch(data: bytes | bytearray) -> np.ndarray:
    """45 packed bytes -> 30 uint16 touch values (finger-major: index, middle, ring, pinky, thumb)."""
    if len(data) != TOUCH_BYTES:
        raise ProtocolError(f"touch block must be {TOUCH_BYTES} bytes, got {len(data)}", "length")
    b = np.frombuffer(bytes(data), dtype=np.uint8).astype(np.uint16).reshape(-1, 3)
    out = np.empty(N_TOUCH, dtype=np.uint16)
    out[0::2] = (b[:, 0] | (b[:, 1] << 8)) & 0x0FFF
    out[1::2] = (b[:, 1] | (b[:, 2] << 8)) >> 4
    return out


@dataclass(frozen=True)
class HandReply:
    """One parsed reply, still in the hardware's sign convention (``*_hw``)."""

    reply_variant: int
    header: int
    positions_deg_hw: np.ndarray
    currents_a: np.ndarray | None  # variants 1 and 3
    velocities_dps_hw: np.ndarray | None  # variants 2 and 3
    touch: np.ndarray | None  # variants 1 and 2
    status: int


def parse_reply(frame: bytes | bytearray, reply_variant: int) -> HandReply:
    """Parse and check one (unstuffed) reply frame; ProtocolError says why a frame is refused.

    The header byte must be the format header of the requested variant (0x10, 0x11, 0x12) as well
    as the checksum right: an 8-bit additive checksum alone accepts about one misaligned frame in
    256. A wrong header is reported as "misaligned" (a frame that starts at the wrong byte, or is
    not a position-mode reply), before the checksum is looked at.
    """
    _check_variant(reply_variant)
    frame = bytes(frame)
    expected = REPLY_LENGTH[reply_variant]
    if len(frame) != expected:
        kind = "short" if len(frame) < expected else "long"
        raise ProtocolError(
            f"{kind} reply: variant {reply_variant} is {expected} bytes, got {len(frame)}", kind
        )
    header = POSITION_MODE_BYTE[reply_variant]
    if frame[0] != header:
        raise ProtocolError(
            f"misaligned reply: header byte {frame[0]:#04x}, expected {header:#04x} for variant "
            f"{reply_variant}", "misaligned")
    if not frame_sum_ok(frame):
        raise ProtocolError(
            f"reply checksum mismatch (byte sum {sum(frame) & 0xFF:#04x}, expected 0)", "checksum"
        )
    pairs = np.array(struct.unpack_from("<12h", frame, 1), dtype=float).reshape(N_JOINTS, 2)
    positions = counts_to_deg(pairs[:, 0])
    currents = velocities = touch = None
    if reply_variant == 1:
        currents = pairs[:, 1] / CURRENT_COUNTS_PER_AMP
        touch = unpack_touch(frame[25 : 25 + TOUCH_BYTES])
    elif reply_variant == 2:
        velocities = _velocity_counts_to_dps(pairs[:, 1])
        touch = unpack_touch(frame[25 : 25 + TOUCH_BYTES])
    else:
        currents = pairs[:, 1] / CURRENT_COUNTS_PER_AMP
        velocities = _velocity_counts_to_dps(np.array(struct.unpack_from("<6h", frame, 25)))
    return HandReply(reply_variant, frame[0], positions, currents, velocities, touch, frame[-2])


def _velocity_counts_to_dps(counts: np.ndarray) -> np.ndarray:
    return np.asarray(counts, dtype=float) * VELOCITY_FULL_SCALE_DPS / INT16_LIMIT / 4.0


def _velocity_dps_to_counts(dps: float) -> int:
    c = int(round(float(dps) * 4.0 * INT16_LIMIT / VELOCITY_FULL_SCALE_DPS))
    return max(-INT16_LIMIT - 1, min(INT16_LIMIT, c))


def _current_a_to_counts(amps: float) -> int:
    c = int(round(float(amps) * CURRENT_COUNTS_PER_AMP))
    return max(-INT16_LIMIT - 1, min(INT16_LIMIT, c))


def encode_reply(
    reply_variant: int,
    positions_deg_hw: np.ndarray,
    *,
    currents_a: np.ndarray | None = None,
    velocities_dps_hw: np.ndarray | None = None,
    touch: np.ndarray | None = None,
    status: int = 0,
    header: int | None = None,
) -> bytes:
    """Build a reply frame as a hand sends it (for simulated hands and tests)."""
    _check_variant(reply_variant)
    pos = np.asarray(positions_deg_hw, dtype=float).reshape(N_JOINTS)
    cur = np.zeros(N_JOINTS) if currents_a is None else np.asarray(currents_a, float)
    vel = np.zeros(N_JOINTS) if velocities_dps_hw is None else np.asarray(velocities_dps_hw, float)
    tch = np.zeros(N_TOUCH, dtype=int) if touch is None else np.asarray(touch)
    hdr = POSITION_MODE_BYTE[reply_variant] if header is None else header
    body = bytearray([hdr & 0xFF])
    for i in range(N_JOINTS):
        second = _velocity_dps_to_counts(vel[i]) if reply_variant == 2 else _current_a_to_counts(cur[i])
        body += struct.pack("<hh", deg_to_counts(pos[i]), second)
    if reply_variant in (1, 2):
        body += pack_touch(tch)
    else:
        body += struct.pack("<6h", *(_velocity_dps_to_counts(v) for v in vel))
    body.append(status & 0xFF)
    body.append(checksum(body))
    assert len(body) == REPLY_LENGTH[reply_variant]
    return bytes(body)


# --- byte stuffing -----------------------------------------------------------------------------


def stuff(payload: bytes | bytearray) -> bytes:
    """Wrap a frame in 0x7E delimiters, escaping 0x7E/0x7D inside it as 0x7D, byte ^ 0x20."""
    out = bytearray([FRAME_BYTE])
    for b in payload:
        if b in (FRAME_BYTE, ESCAPE_BYTE):
            out += bytes([ESCAPE_BYTE, b ^ ESCAPE_XOR])
        else:
            out.append(b)
    out.append(FRAME_BYTE)
    return bytes(out)


class Unstuffer:
    """Streaming decoder for stuffed frames: feed any chunks of bytes, get whole frames back.

    Bytes outside a frame are skipped, so the decoder resynchronises on the next delimiter after
    line noise. Back-to-back frames may share one delimiter, or each bring their own.
    """

    def __init__(self, max_frame: int = 256) -> None:
        self.max_frame = max_frame
        self.dropped_bytes = 0  # bytes discarded while out of sync or in over-long frames
        self.reset()

    def reset(self) -> None:
        self._buf = bytearray()
        self._in_frame = False
        self._escaped = False

    def feed(self, data: bytes | bytearray) -> list[bytes]:
        frames: list[bytes] = []
        for b in data:
            if b == FRAME_BYTE:
                if self._in_frame and self._buf:
                    if self._escaped:  # an escape right before a delimiter: broken frame
                        self.dropped_bytes += len(self._buf) + 1
                    else:
                        frames.append(bytes(self._buf))
                self._buf = bytearray()
                self._in_frame = True
                self._escaped = False
                continue
            if not self._in_frame:
                self.dropped_bytes += 1
                continue
            if b == ESCAPE_BYTE and not self._escaped:
                self._escaped = True
                continue
            if self._escaped:
                b ^= ESCAPE_XOR
                self._escaped = False
            self._buf.append(b)
            if len(self._buf) > self.max_frame:
                self.dropped_bytes += len(self._buf)
                self.reset()
        return frames
