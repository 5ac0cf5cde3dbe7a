"""A simulated Ability Hand on a pseudo-terminal, speaking the hand's serial protocol.

It parses position command frames written to the port (checksum, mode, address), moves its
joints to the commanded angles and answers each valid command with a reply frame of the requested
variant built from its joint angles and touch values. Faults can be queued for the next replies
(bad checksum, short reply, no reply) or the hand can be silenced altogether.
"""

from __future__ import annotations

import collections
import os
import pty
import select
import threading
import time
import tty

import numpy as np
from hato_drivers.ability_hand import protocol as p


class SimulatedAbilityHand:
    def __init__(
        self,
        *,
        address: int = p.DEFAULT_ADDRESS,
        byte_stuffing: bool = False,
        touch: np.ndarray | None = None,
        positions_deg_hw: np.ndarray | None = None,
        follow_commands: bool = True,
    ) -> None:
        self.address = address
        self.byte_stuffing = byte_stuffing
        self.touch = np.full(p.N_TOUCH, 300) if touch is None else np.asarray(touch)
        self.positions_deg_hw = (
            np.zeros(p.N_JOINTS) if positions_deg_hw is None else np.asarray(positions_deg_hw, float)
        )
        self.follow_commands = follow_commands
        # hardware sign convention: the rotator's entries are negative
        self.currents_a_hw = np.array([0.1, 0.2, 0.3, 0.4, 0.5, -0.6])
        self.velocities_dps_hw = np.array([10.0, 20.0, 30.0, 40.0, 50.0, -60.0])
        self.status = 0
        self.faults: collections.deque[str] = collections.deque()
        self.silent = False
        self.commands: list[p.PositionCommand] = []
        self.frames: list[tuple[float, bytes]] = []  # (monotonic arrival, frame) of each command
        self.rejected_bytes = 0
        self.replies_sent = 0
        self._lock = threading.Lock()
        self._master, self._slave = pty.openpty()
        tty.setraw(self._slave)
        self.path = os.ttyname(self._slave)
        self._buf = bytearray()
        self._unstuffer = p.Unstuffer()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    # --- control from the test ---------------------------------------------------------------
    def queue_faults(self, *faults: str) -> None:
        """Apply faults to the next replies: 'checksum', 'short', 'misaligned' (the reply rotated
        by one byte: its checksum still passes), 'silent' or 'ok'."""
        with self._lock:
            self.faults.extend(faults)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    # --- the hand --------------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master], [], [], 0.02)
            if not ready:
                continue
            try:
                data = os.read(self._master, 4096)
            except OSError:
                return
            for frame in self._frames(data):
                self._on_command(frame)

    def _frames(self, data: bytes) -> list[bytes]:
        if self.byte_stuffing:
            return self._unstuffer.feed(data)
        self._buf += data
        frames = []
        while len(self._buf) >= p.COMMAND_LENGTH:
            candidate = bytes(self._buf[: p.COMMAND_LENGTH])
            if p.frame_sum_ok(candidate) and candidate[1] in p.REPLY_VARIANT_OF_MODE:
                frames.append(candidate)
                del self._buf[: p.COMMAND_LENGTH]
            else:  # out of step: slide by one byte, as a hand resynchronising would
                del self._buf[0]
                self.rejected_bytes += 1
        return frames

    def _on_command(self, frame: bytes) -> None:
        try:
            cmd = p.decode_position_command(frame)
        except p.ProtocolError:
            self.rejected_bytes += len(frame)
            return
        if cmd.address != self.address:
            return  # another hand's frame
        with self._lock:
            self.commands.append(cmd)
            self.frames.append((time.monotonic(), bytes(frame)))
            if self.follow_commands:
                self.positions_deg_hw = cmd.deg_hw.copy()
            fault = self.faults.popleft() if self.faults else "ok"
            if self.silent or fault == "silent":
                return
            reply = p.encode_reply(
                cmd.reply_variant,
                self.positions_deg_hw,
                currents_a=self.currents_a_hw,
                velocities_dps_hw=self.velocities_dps_hw,
                touch=self.touch,
                status=self.status,
            )
        if fault == "checksum":
            reply = bytearray(reply)
            reply[5] ^= 0x40
            reply = bytes(reply)
        elif fault == "short":
            reply = reply[: len(reply) // 2]
        elif fault == "misaligned":
            reply = reply[1:] + reply[:1]
        # stuffed: a short reply is a whole frame whose content is too short
        out = p.stuff(reply) if self.byte_stuffing else reply
        os.write(self._master, out)
        self.replies_sent += 1
