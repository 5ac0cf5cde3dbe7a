"""inference_server node: runs a policy checkpoint on the newest observation, over and over.

    python -m hato_policy.inference_server --ros-args -p checkpoint:=runs/handover/checkpoint

Subscribes to /policy/observation and keeps only the newest one (:class:`LatestSlot`); a worker
thread predicts a chunk from it (with the observation's committed prefix when it carries one,
for inpainting) and publishes it on /policy/action_chunk tagged with the observation's step and
the inference time. It can run on another host of the same ROS domain (a GPU PC serving the
robot PC). Its checkpoint, observation spec, sampling (sampler, steps, backend), rate, latency
and model time per chunk go to /policy/server_status (latched; the policy node reads the spec
from it) and to the log. ``sampler`` / ``inference_steps`` override the checkpoint's without
retraining; ``backend`` onnx or auto runs the model on ONNX Runtime, falling back to torch.
"""

from __future__ import annotations

import math
import os
import statistics
import time
from collections import deque
from typing import Any

import numpy as np

from hato import graph, rig, topics
from hato.graph import Node, ParameterDescriptor
from hato.graph.msgs import get_message
from hato_policy import observation as ob
from hato_policy.serving import (
    DEFAULT_BACKEND,
    InferenceWorker,
    LatestSlot,
    RateStats,
    Request,
    action_names,
    check_options,
    load_runner,
)

PolicyObservation = get_message("hato_msgs/msg/PolicyObservation")
ActionChunk = get_message("hato_msgs/msg/ActionChunk")
DiagnosticStatus = get_message("diagnostic_msgs/msg/DiagnosticStatus")
KeyValue = get_message("diagnostic_msgs/msg/KeyValue")


def status_msg(name: str, level: int, message: str, values: dict[str, Any]) -> Any:
    msg = DiagnosticStatus()
    # 0 OK, 1 WARN, 2 ERROR; a `byte` field: rclpy's generated class holds bytes of length 1
    msg.level = bytes([int(level)]) if isinstance(msg.level, bytes) else int(level)
    msg.name, msg.message, msg.hardware_id = name, message, ""
    kvs = []
    for k, v in values.items():
        kv = KeyValue()
        kv.key, kv.value = str(k), (f"{v:.6g}" if isinstance(v, float) else str(v))
        kvs.append(kv)
    msg.values = kvs
    return msg


def status_values(msg: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.values}


class InferenceServer(Node):
    def __init__(self, runner: Any = None, **kwargs: Any) -> None:
        super().__init__("inference_server", **kwargs)
        d = ParameterDescriptor
        self.checkpoint = str(self.declare_parameter("checkpoint", "", d(
            description="checkpoint directory (EMA weights, config, normalisation)")).value)
        device = str(self.declare_parameter("device", "auto", d(
            description="torch device: auto (cuda when present, else cpu), cpu, cuda, cuda:1")
        ).value)
        threads = int(self.declare_parameter("threads", 0, d(
            description="torch CPU threads (0: half the cores, at least one)")).value)
        nice = int(self.declare_parameter("nice", 5, d(
            description="raise this process's nice value by this much, so that on a shared "
                        "machine the control loop and the drivers run first (0: leave it)")
        ).value)
        if nice > 0:
            os.nice(nice)
        status_period = float(self.declare_parameter("status_period", 1.0, d(
            description="seconds between status messages")).value)
        self.log_period = float(self.declare_parameter("log_period", 10.0, d(
            description="seconds between rate / latency log lines")).value)
        self.seed_by_step = bool(self.declare_parameter("seed_by_step", False, d(
            description="seed each prediction with its observation's step, so the same "
                        "observations give the same chunks (the lockstep clock)")).value)
        sampler = str(self.declare_parameter("sampler", "", d(
            description="denoising sampler: ddpm or ddim (empty: the checkpoint's)")).value)
        steps = int(self.declare_parameter("inference_steps", 0, d(
            description="denoising steps, 1..the training steps (0: the checkpoint's)")).value)
        backend = str(self.declare_parameter("backend", DEFAULT_BACKEND, d(
            description="model backend: torch, onnx (ONNX Runtime on the CPU; falls back to "
                        "torch with a warning) or auto (onnx where it works, else torch)")
        ).value)
        if not (math.isfinite(status_period) and status_period > 0):
            raise ValueError(f"parameter status_period must be positive, got {status_period}")
        check_options(sampler, steps, backend)
        if runner is None:
            runner = load_runner(self.checkpoint, device, threads, sampler, steps, backend)
        elif sampler or steps:
            set_sampling = getattr(runner, "set_sampling", None)
            if set_sampling is None:
                raise ValueError("parameters sampler / inference_steps need a runner with "
                                 "set_sampling")
            set_sampling(sampler or None, steps or None)
        self.runner = runner
        self.chunk_times: deque[float] = deque(maxlen=50)  # seconds of runner.predict alone
        self.spec = ob.ObservationSpec.of(self.runner)
        self.device = str(getattr(self.runner, "device", device))
        self.names = action_names()
        self.rejected = 0
        self.last_error = ""
        self.slot = LatestSlot()
        self.stats = RateStats()
        self.pub = self.create_publisher(ActionChunk, topics.POLICY_ACTION_CHUNK,
                                         graph.topic_qos(topics.POLICY_ACTION_CHUNK))
        self.pub_status = self.create_publisher(DiagnosticStatus, topics.POLICY_SERVER_STATUS,
                                                graph.topic_qos(topics.POLICY_SERVER_STATUS))
        self.create_subscription(PolicyObservation, topics.POLICY_OBSERVATION, self.on_obs,
                                 graph.topic_qos(topics.POLICY_OBSERVATION))
        self.worker = InferenceWorker(self.slot, self._predict, self._publish, self._failed,
                                      self.stats)
        self.worker.start()
        self.create_timer(status_period, self.publish_status)
        self._last_log = self._now()
        self.publish_status()
        note = str(getattr(self.runner, "backend_note", ""))
        if note:
            self.get_logger().warn(f"backend {backend} not in use ({note}): serving with torch")
        self.get_logger().info(
            f"serving {self.checkpoint or 'an in-process runner'} on {self.device}: fields "
            f"{list(self.spec.fields)}, images {self.spec.image_size}, horizon "
            f"{self.runner.horizon}, {self._sampling_text()}")

    def sampling(self) -> dict[str, Any]:
        """Sampler, steps and backend in use ("" / 0 for a runner that does not say)."""
        s = dict(getattr(self.runner, "sampling", None) or {})
        return {"sampler": str(s.get("sampler", "")),
                "inference_steps": int(s.get("inference_steps", 0)),
                "backend": str(getattr(self.runner, "backend", "torch"))}

    def _sampling_text(self) -> str:
        s = self.sampling()
        return f"{s['sampler'] or '?'} {s['inference_steps'] or '?'} steps on {s['backend']}"

    def chunk_ms(self) -> float:
        """Median model time of the last chunks (nan before the first)."""
        times = list(self.chunk_times)
        return 1e3 * statistics.median(times) if times else float("nan")

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_obs(self, msg: Any) -> None:
        self.slot.put(int(msg.step), msg)  # decoded by the worker: the callback never blocks

    def _predict(self, req: Request) -> np.ndarray:
        _step, obs, prefix = ob.decode(req.payload, self.spec)
        if prefix is not None and len(prefix) >= self.runner.horizon:
            prefix = prefix[: self.runner.horizon - 1]
        seed = req.step if self.seed_by_step else None
        t0 = time.perf_counter()
        chunk = np.asarray(self.runner.predict(obs, prefix=prefix, seed=seed), dtype=np.float32)
        self.chunk_times.append(time.perf_counter() - t0)
        req.prefix_length = 0 if prefix is None else len(prefix)
        return chunk

    def _publish(self, req: Request, chunk: np.ndarray, seconds: float) -> None:
        msg = ActionChunk()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.start_step = req.step
        msg.horizon, msg.action_dim = int(chunk.shape[0]), int(chunk.shape[1])
        msg.names = self.names
        msg.data = np.ascontiguousarray(chunk, dtype=np.float32).reshape(-1)
        msg.inference_time = float(seconds)
        msg.prefix_length = int(req.prefix_length)
        self.pub.publish(msg)
        now = self._now()
        if now - self._last_log >= self.log_period:
            self._last_log = now
            s = self.stats.summary()
            self.get_logger().info(
                f"{s['rate_hz']:.2f} chunks/s, latency {s['latency_mean_s'] * 1e3:.0f} ms "
                f"(p95 {s['latency_p95_s'] * 1e3:.0f} ms), {int(s['chunks'])} chunks, "
                f"{self.slot.replaced} observations superseded, {self.rejected} rejected")

    def _failed(self, req: Request, err: Exception) -> None:
        self.rejected += 1
        text = f"observation of step {req.step} rejected: {err}"
        if text != self.last_error:
            self.get_logger().warn(text)
        self.last_error = text

    def publish_status(self) -> None:
        s = self.stats.summary()
        values = {
            "checkpoint": self.checkpoint, "device": self.device,
            "obs_fields": ",".join(self.spec.fields),
            "image_size": f"{self.spec.image_size[0]}x{self.spec.image_size[1]}",
            "horizon": int(self.runner.horizon), "action_dim": int(self.runner.action_dim),
            "prefix_steps": int(getattr(self.runner, "prefix_steps", 0)),
            "control_rate_hz": float(getattr(self.runner, "control_rate_hz",
                                             rig.CONTROL_RATE_HZ)),
            "rate_hz": s["rate_hz"], "latency_mean_s": s["latency_mean_s"],
            "latency_p95_s": s["latency_p95_s"], "chunks": int(s["chunks"]),
            "observations": self.slot.received, "superseded": self.slot.replaced,
            "rejected": self.rejected, "last_error": self.last_error,
            **self.sampling(), "chunk_ms": self.chunk_ms(),
        }
        text = (f"{s['rate_hz']:.2f} chunks/s, latency {s['latency_mean_s'] * 1e3:.0f} ms "
                f"({self._sampling_text()}, {self.chunk_ms():.1f} ms a chunk)"
                if s["chunks"] else f"waiting for observations ({self._sampling_text()})")
        self.pub_status.publish(status_msg("inference_server", 0, text, values))

    def close(self) -> None:
        self.worker.stop()


def main(args: list[str] | None = None) -> int:
    return graph.run_node(InferenceServer, args)


if __name__ == "__main__":
    raise SystemExit(main())
