"""Executors: wait on every subscription of their nodes, run callbacks and due timers.

One DDS WaitSet per executor holds a read condition per subscription and a guard condition that
wakes it when entities change or on shutdown. Timers on the system clock bound the wait; timers on
simulated time fire as /clock messages arrive (each one wakes the wait set).
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

from cyclonedds.core import WaitSet

from hato.graph.context import Context, default_context, delete_entity
from hato.graph.node import Node, Subscription, Timer

_MAX_WAIT_NS = 200_000_000  # re-check shutdown and simulated-time timers at least this often


class ExternalShutdownException(Exception):
    """The context was shut down while spinning."""


class Executor:
    def __init__(self, *, context: Context | None = None) -> None:
        self.context = context or default_context
        self._nodes: list[Node] = []
        self._lock = threading.RLock()
        self._ws: WaitSet | None = None
        self._guard = None
        self._attached: dict[int, object] = {}  # id -> condition now in the wait set
        self._shutdown = False

    # --- nodes -------------------------------------------------------------------------------
    def add_node(self, node: Node) -> bool:
        with self._lock:
            if node in self._nodes:
                return False
            self._nodes.append(node)
            node.executor = self
        self.wake()
        return True

    def remove_node(self, node: Node) -> None:
        with self._lock:
            if node in self._nodes:
                self._nodes.remove(node)
                node.executor = None
        self.wake()

    def get_nodes(self) -> list[Node]:
        return list(self._nodes)

    def wake(self) -> None:
        if self._guard is not None:
            self._guard.set(True)

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        self._shutdown = True
        self.wake()
        with self._lock:
            for node in list(self._nodes):
                node.executor = None
            self._nodes.clear()
            if self._ws is not None:
                delete_entity(self._ws)
                self._ws = None
        return True

    # --- waiting -----------------------------------------------------------------------------
    def _subscriptions(self) -> list[Subscription]:
        return [s for n in list(self._nodes) for s in list(n.subscriptions)]

    def _timers(self) -> list[Timer]:
        return [t for n in list(self._nodes) for t in list(n.timers)]

    def _sync_waitset(self) -> WaitSet:
        with self._lock:
            if self._ws is None:
                participant = self.context.participant
                self._ws = WaitSet(participant)
                self._guard = self.context.guard_condition()
                self._ws.attach(self._guard)
                self._attached = {}
            subs = self._subscriptions()
            live = {id(s.condition) for s in subs}
            for key in [k for k in self._attached if k not in live]:
                del self._attached[key]  # destroyed with its subscription (which detached it)
            for sub in subs:
                key = id(sub.condition)
                # A subscription whose callback is running stays out of the wait set, or its
                # pending samples would wake the wait at once, again and again.
                if sub.busy and key in self._attached:
                    self._ws.detach(sub.condition)
                    del self._attached[key]
                elif not sub.busy and key not in self._attached:
                    self._ws.attach(sub.condition)
                    self._attached[key] = sub.condition
            return self._ws

    def _wait(self, timeout_sec: float | None) -> None:
        ws = self._sync_waitset()
        limit = _MAX_WAIT_NS if timeout_sec is None or timeout_sec < 0 else int(timeout_sec * 1e9)
        timers = [t for t in self._timers() if not t.busy]
        for t in timers:
            due = t.time_until_next_call()
            if due is not None and not t.clock.ros_time_is_active:
                limit = min(limit, max(0, due))
        if limit > 0 and not any(t.is_ready() for t in timers):
            ws.wait(limit)
        if self._guard is not None:
            self._guard.set(False)

    def _ready_messages(self) -> list:
        work = []
        for sub in self._subscriptions():
            if sub.busy:
                continue
            samples = sub.take()
            if samples:
                work.append((sub, samples))
        return work

    def _ready_timers(self) -> list:
        # Checked after the messages ran, so a /clock message moves simulated time first.
        return [(t, None) for t in self._timers() if not t.busy and t.is_ready()]

    def _check_ok(self) -> None:
        if not self.context.ok() or self._shutdown:
            raise ExternalShutdownException()

    # --- spinning ----------------------------------------------------------------------------
    def spin_once(self, timeout_sec: float | None = None) -> None:
        """Wait up to ``timeout_sec`` for work, then run every ready callback."""
        self._check_ok()
        self._wait(timeout_sec)
        if not self.context.ok():
            return
        self._run(self._ready_messages())
        self._run(self._ready_timers())

    def spin(self) -> None:
        while self.context.ok() and not self._shutdown:
            self.spin_once(None)

    def spin_until(self, predicate, timeout_sec: float) -> bool:
        """Spin until predicate() is true or the timeout passes; returns predicate()."""
        from hato.graph import spin_until

        return spin_until(self, predicate, timeout_sec)

    def _run(self, work: list) -> None:
        for entity, samples in work:
            _execute(entity, samples)


def _execute(entity, samples) -> None:
    if isinstance(entity, Timer):
        entity.call()
    else:
        entity.dispatch(samples)


class SingleThreadedExecutor(Executor):
    pass


class MultiThreadedExecutor(Executor):
    """Runs ready callbacks on a thread pool; a mutually exclusive group runs one at a time."""

    def __init__(self, num_threads: int | None = None, *, context: Context | None = None) -> None:
        super().__init__(context=context)
        self._pool = ThreadPoolExecutor(max_workers=num_threads or 4,
                                        thread_name_prefix="hato-executor")

    def _run(self, work: list) -> None:
        if not work:
            return
        for entity, samples in work:
            entity.busy = True
            self._pool.submit(self._guarded, entity, samples)

    def _guarded(self, entity, samples) -> None:
        group = entity.callback_group
        try:
            if group.reentrant:
                _execute(entity, samples)
            else:
                with group.lock:
                    _execute(entity, samples)
        finally:
            entity.busy = False
            self.wake()

    def shutdown(self, timeout_sec: float | None = None) -> bool:
        super().shutdown(timeout_sec)
        self._pool.shutdown(wait=timeout_sec is None or timeout_sec > 0, cancel_futures=True)
        return True
