"""The inference server's core, without ROS: one slot for the newest observation, a worker thread
that runs the policy on it again and again, and rate / latency statistics.

The slot never queues: an observation that arrives while the model is busy replaces the one
waiting, so every prediction is made from the freshest observation there is (the paper's server
keeps only the newest observation and its control step). Each observation is predicted from at
most once.
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hato_policy.config import BACKENDS, SAMPLERS


@dataclass
class Request:
    step: int
    payload: Any  # whatever the caller puts in (the node: the raw message, decoded in the worker)
    received: float  # time.monotonic() on arrival
    prefix_length: int = 0  # committed rows the prediction kept (set by the predict function)


class LatestSlot:
    """Holds at most one request: put() replaces, take() waits for one and empties the slot."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: Request | None = None
        self.replaced = 0  # requests overwritten before the worker took them
        self.received = 0

    def put(self, step: int, payload: Any) -> None:
        with self._cond:
            if self._item is not None:
                self.replaced += 1
            self._item = Request(int(step), payload, time.monotonic())
            self.received += 1
            self._cond.notify()

    def take(self, timeout: float | None = None) -> Request | None:
        with self._cond:
            if self._item is None:
                self._cond.wait(timeout)
            item, self._item = self._item, None
            return item

    def wake(self) -> None:
        with self._cond:
            self._cond.notify_all()


class RateStats:
    """Chunks per second and inference latency over a sliding window."""

    def __init__(self, window_s: float = 10.0) -> None:
        self.window_s = window_s
        self._events: deque[tuple[float, float]] = deque()  # (finish time, inference seconds)
        self.total = 0
        self._lock = threading.Lock()

    def add(self, finished: float, seconds: float) -> None:
        with self._lock:
            self._events.append((finished, seconds))
            self.total += 1
            self._trim(finished)

    def _trim(self, now: float) -> None:
        while self._events and now - self._events[0][0] > self.window_s:
            self._events.popleft()

    def summary(self, now: float | None = None) -> dict[str, float]:
        now = time.monotonic() if now is None else now
        with self._lock:
            self._trim(now)
            ev = list(self._events)
        if not ev:
            return {"rate_hz": 0.0, "latency_mean_s": float("nan"),
                    "latency_p95_s": float("nan"), "chunks": float(self.total)}
        lat = np.array([s for _, s in ev])
        span = max(now - ev[0][0] + float(lat[0]), 1e-9)
        return {"rate_hz": len(ev) / span, "latency_mean_s": float(lat.mean()),
                "latency_p95_s": float(np.percentile(lat, 95)), "chunks": float(self.total)}


class InferenceWorker:
    """Runs ``predict(request) -> chunk`` on the newest request in a thread of its own and hands
    each result to ``publish(request, chunk, seconds)``. A request that fails is counted and its
    error passed to ``on_error``; the worker goes on with the next one."""

    def __init__(self, slot: LatestSlot, predict: Callable[[Request], np.ndarray],
                 publish: Callable[[Request, np.ndarray, float], None],
                 on_error: Callable[[Request, Exception], None] | None = None,
                 stats: RateStats | None = None) -> None:
        self.slot = slot
        self.predict = predict
        self.publish = publish
        self.on_error = on_error
        self.stats = stats or RateStats()
        self.failures = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="inference", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 5.0) -> None:
        self._stop.set()
        self.slot.wake()
        if self._thread.is_alive():
            self._thread.join(timeout)

    def _loop(self) -> None:
        while not self._stop.is_set():
            req = self.slot.take(timeout=0.2)
            if req is None:
                continue
            t0 = time.monotonic()
            try:
                chunk = self.predict(req)
            except Exception as e:  # noqa: BLE001 - a bad observation must not stop the server
                self.failures += 1
                if self.on_error is not None:
                    self.on_error(req, e)
                continue
            dt = time.monotonic() - t0
            self.stats.add(time.monotonic(), dt)
            self.publish(req, chunk, dt)


def inference_threads(requested: int = 0) -> int:
    """Torch CPU threads for inference: ``requested``, or (0) half the cores, at least one.

    The server shares the machine with the sim, the policy node and the drivers; torch's default
    (every core) makes its OpenMP workers spin against them, and on a busy 2-core machine one
    chunk of the cpu-small model then took 7-35 s instead of 0.2-0.6 s with one thread."""
    if requested < 0:
        raise ValueError(f"threads must be >= 0, got {requested}")
    return requested or max(1, (os.cpu_count() or 2) // 2)


DEFAULT_BACKEND = "auto"  # ONNX Runtime where it works: about 3x faster a chunk on a CPU


def check_options(sampler: str, inference_steps: int, backend: str) -> None:
    """The server's sampling parameters, checked before a model loads ("" / 0: the
    checkpoint's; the step count's upper bound is the checkpoint's training steps)."""
    if sampler and sampler not in SAMPLERS:
        raise ValueError(f"parameter sampler must be one of {list(SAMPLERS)} or empty (the "
                         f"checkpoint's), got {sampler!r}")
    if inference_steps < 0:
        raise ValueError(f"parameter inference_steps must be >= 0 (0: the checkpoint's), got "
                         f"{inference_steps}")
    if backend not in BACKENDS:
        raise ValueError(f"parameter backend must be one of {list(BACKENDS)}, got {backend!r}")


def load_runner(checkpoint: str, device: str = "auto", threads: int = 0, sampler: str = "",
                inference_steps: int = 0, backend: str = "torch") -> Any:
    """A warmed-up :class:`hato_policy.runner.PolicyRunner` (imported here so that nodes which
    never load a model never import torch), with ``inference_threads(threads)`` torch threads,
    sampling with ``sampler`` / ``inference_steps`` ("" / 0: the checkpoint's) on ``backend``."""
    if not checkpoint:
        raise ValueError("parameter checkpoint is empty: give a checkpoint directory")
    check_options(sampler, inference_steps, backend)
    import torch

    from hato_policy.runner import PolicyRunner

    torch.set_num_threads(inference_threads(threads))

    runner = PolicyRunner.from_checkpoint(checkpoint, device=device, backend=backend,
                                          sampler=sampler or None,
                                          steps=inference_steps or None)
    runner.warmup()
    return runner


def action_names() -> list[str]:
    """Names of the 24 action dimensions (ActionChunk.names), in hato.rig.ACTION_LAYOUT order."""
    from hato import rig

    out: list[str] = []
    for side in rig.SIDES:
        out += rig.arm_joint_names(side) + rig.hand_joint_names(side)
    return out
