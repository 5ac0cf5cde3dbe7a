"""How node programs stop on SIGTERM and Ctrl-C, without DDS (``hato up`` imports it).

A node program turns SIGTERM into :class:`Terminated` and SIGINT into :class:`Interrupted`, both
KeyboardInterrupts, so every ``except KeyboardInterrupt`` stops on them. They are subclasses on
purpose: CPython (3.11) remembers a KeyboardInterrupt itself that left code run by ``exec()``
(dataclasses, named tuples and lazy imports build their methods that way) as unhandled, even
when it was caught, and then ends the process with SIGINT: exit status -2 and no traceback.
A launcher starts node programs inside :func:`stop_signals_held` and through
:mod:`hato.node_program`, so a stop sent while the child's interpreter starts (before any handler
exists) waits for the handlers, which are installed before the node's imports; and it records
each process before the held stop is let through (:func:`popen_held`'s ``keep``).
"""

from __future__ import annotations

import contextlib
import signal
import subprocess
import threading
from collections.abc import Callable, Iterator

STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)
_took_over: list[bool] = []  # set once a node's run_node handles the stop signals


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived (a supervisor's stop)."""


class Interrupted(KeyboardInterrupt):
    """SIGINT arrived (Ctrl-C)."""


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def stop_signals_held() -> Iterator[None]:
    """Block SIGTERM and SIGINT in this thread meanwhile: a child started here inherits the
    block, and :func:`install_stop_handlers` in it releases what arrived in the meantime. A stop
    sent to this process meanwhile is handled on leaving."""
    if not _main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def popen_held(cmd: list[str], keep: Callable[[subprocess.Popen], object] | None = None,
               **kwargs: object) -> subprocess.Popen:
    """Start a node program (:meth:`hato.roles.NodeSpec.program`) with the stop signals held, so a
    stop that arrives while it starts waits for its handlers instead of killing it.

    ``keep(process)`` runs while they are still held: a stop sent to this launcher meanwhile is
    raised only after the launcher has recorded the new process, so it stops that one too (raised
    between the start and the caller's assignment, it would leave the process running, unknown)."""
    with stop_signals_held():
        proc = subprocess.Popen(cmd, **kwargs)
        if keep is not None:
            keep(proc)
        return proc


def node_took_over() -> bool:
    """Whether a node's own stop handling (:func:`hato.graph.run_node`) has begun."""
    return bool(_took_over)


def install_stop_handlers(on_repeated_term: Callable[[], None] | None = None,
                          node: bool = False) -> None:
    """In the main thread: SIGTERM raises :class:`Terminated` once (a further one calls
    ``on_repeated_term``, or raises again when it is None), SIGINT raises :class:`Interrupted`
    (also where the shell started the program with SIGINT ignored); then the stop signals a
    launcher held back are let through. ``node``: the caller is the node's run_node."""
    if node:
        _took_over.append(True)
    raised: list[int] = []

    def on_term(signum: int, _frame: object) -> None:
        if raised and on_repeated_term is not None:
            on_repeated_term()
            return
        raised.append(signum)
        raise Terminated

    def on_int(_signum: int, _frame: object) -> None:
        raise Interrupted

    signal.signal(signal.SIGTERM, on_term)
    signal.signal(signal.SIGINT, on_int)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)
