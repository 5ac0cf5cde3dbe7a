"""Lockstep ticks: the sim waits for every controller, and every controller answers each tick.

In the sim bridge's ``lockstep`` clock mode (see hato_sim.sim_bridge) simulated time advances one
control tick (1 / state_hz) at a time. The bridge publishes /clock and the rig state stamped with
the tick's time ``t``, then waits until each of its ``lockstep_topics`` carried a message whose
``header.stamp`` is ``t``: that message is the participant's *answer* to the tick. A participant
with nothing to command answers with an empty message (a JointState with no names) stamped ``t``.

A participant answers tick ``t`` once it holds all of that tick's inputs (each stamped ``t``), and
computes only from them, so what it sends does not depend on message timing: the same seed gives
the same episode on a fast or a slow machine. :class:`TickGate` does that bookkeeping. A tick that
arrives again (the bridge re-sends a tick nobody answered, say because a message was lost while a
node was starting) is answered again with the same message.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any


def stamp_ns(msg: Any) -> int:
    """``header.stamp`` of a message in nanoseconds."""
    s = msg.header.stamp
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


class TickGate:
    """Calls ``on_tick(t_ns)`` once every input key has been fed a message stamped ``t_ns``.

    ``on_repeat(t_ns)`` runs when an input of the tick already answered arrives again (the
    participant then re-sends its answer). Older stamps are ignored.
    """

    def __init__(self, keys: Iterable[str], on_tick: Callable[[int], None],
                 on_repeat: Callable[[int], None] | None = None):
        self.keys = tuple(keys)
        if not self.keys:
            raise ValueError("a tick gate needs at least one input")
        self.on_tick, self.on_repeat = on_tick, on_repeat
        self.latest: dict[str, int] = {}
        self.answered = -1  # stamp of the last tick answered (ns)
        self.ticks = 0

    def feed(self, key: str, t_ns: int) -> None:
        if key not in self.keys:
            raise KeyError(f"{key!r} is not an input of this gate ({self.keys})")
        if t_ns <= self.answered:
            if t_ns == self.answered and self.on_repeat is not None:
                self.on_repeat(t_ns)
            return
        self.latest[key] = max(self.latest.get(key, -1), t_ns)
        if all(self.latest.get(k) == t_ns for k in self.keys):
            self.answered = t_ns
            self.ticks += 1
            self.on_tick(t_ns)
