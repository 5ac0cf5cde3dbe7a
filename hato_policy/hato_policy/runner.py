"""The inference API deployment calls: one observation in real units -> a (16, 24) action chunk.

``PolicyRunner.from_checkpoint(dir)`` loads the EMA weights, config and statistics. ``predict``
checks every field (a missing, misshaped or non-finite one is a ValueError naming it),
normalises, resizes images to the network size (the model centre-crops them), samples with the
checkpoint's sampler and steps (or those given to ``set_sampling``) and returns denormalised
actions. A committed prefix is kept by replacement inpainting, so a new chunk continues the one
being executed. ``backend`` "onnx" (or "auto") runs the encoder and U-Net on ONNX Runtime
(:mod:`hato_policy.fast_inference`) on a CPU, falling back to torch with a logged reason.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import torch

from hato.data.dataset import resize_image
from hato_policy import checkpoint
from hato_policy.config import BACKENDS

log = logging.getLogger(__name__)


def pick_device(device: str = "auto") -> torch.device:
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(device)


class PolicyRunner:
    def __init__(self, ckpt: checkpoint.Checkpoint, device: str = "auto",
                 backend: str = "torch") -> None:
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
        self.checkpoint = ckpt
        self.config = ckpt.config
        self.device = pick_device(device)
        self.policy = ckpt.build_policy().to(self.device)
        self.normalizer = ckpt.normalizer
        m = self.config.model
        self.horizon: int = m.horizon
        self.action_dim: int = m.action_dim
        self.prefix_steps: int = m.prefix_steps  # > 0: trained to continue a committed prefix
        self.obs_fields: list[str] = m.obs_fields()
        layout = ckpt.dataset
        self.image_size: tuple[int, int] = tuple(int(v) for v in layout["image_size"])
        self.control_rate_hz: float = float(layout["rate_hz"])
        self.train_seeds: list[int] = [int(s) for s in layout.get("train_seeds", [])]
        self.task: str | None = layout.get("task")
        # camera -> [H, W] the training images were recorded at (empty for older checkpoints)
        self.source_image_size: dict[str, list[int]] = dict(layout.get("source_image_size") or {})
        self._shapes = {f: tuple(layout["fields"][f]) for f in self.obs_fields}
        self.requested_backend = backend
        self.backend = "torch"  # the one in use; onnx once ONNX Runtime is set up
        self.backend_note = ""  # why a requested onnx backend is not in use
        self._onnx = None
        if backend != "torch":
            self._start_onnx()

    @classmethod
    def from_checkpoint(cls, path: str | Path, device: str = "auto", backend: str = "torch",
                        sampler: str | None = None, steps: int | None = None) -> PolicyRunner:
        runner = cls(checkpoint.load(path), device, backend)
        if sampler or steps:
            runner.set_sampling(sampler or None, steps or None)
        return runner

    @property
    def sampling(self) -> dict[str, object]:
        """The sampler and step count predictions use now."""
        return {"sampler": self.policy.sampler, "inference_steps": self.policy.inference_steps}

    def set_sampling(self, sampler: str | None = None, steps: int | None = None) -> None:
        """Sample with another sampler and/or step count (None: keep it); no retraining."""
        self.policy.set_sampling(sampler, steps)

    def _start_onnx(self) -> None:
        """ONNX Runtime for a CPU policy; otherwise torch, saying why unless auto chose it."""
        from hato_policy.fast_inference import OnnxPolicy, OnnxUnavailable

        if self.device.type != "cpu":
            if self.requested_backend == "onnx":
                self.backend_note = f"the ONNX backend is for the CPU, not {self.device}"
                log.warning("backend onnx: %s; using torch", self.backend_note)
            return
        try:
            self._onnx = OnnxPolicy(self.policy, self._obs_tensors(self._check_observation()))
            self.backend = "onnx"
        except OnnxUnavailable as e:
            self.backend_note = str(e)
            log.warning("backend %s: %s; using torch", self.requested_backend, e)

    def _obs_tensors(self, obs: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
        out = {}
        for f in self.obs_fields:
            if f not in obs:
                raise ValueError(f"observation lacks field {f!r} (the model needs "
                                 f"{self.obs_fields})")
            x = np.asarray(obs[f])
            if x.shape != self._shapes[f]:
                raise ValueError(f"observation field {f!r} has shape {x.shape}, expected "
                                 f"{self._shapes[f]}")
            if f.startswith("rgb_"):
                if x.dtype != np.uint8:
                    raise ValueError(f"observation field {f!r} must be uint8, got {x.dtype}")
                x = resize_image(x, self.config.model.image_size).transpose(2, 0, 1)
                t = torch.from_numpy(np.ascontiguousarray(x))
            elif f.startswith("depth_"):
                x = resize_image(x, self.config.model.image_size).astype(np.float32)[None]
                t = torch.from_numpy(np.ascontiguousarray(x))
            else:
                x = x.astype(np.float64)
                if not np.all(np.isfinite(x)):
                    raise ValueError(f"observation field {f!r} contains NaN or inf")
                t = torch.from_numpy(self.normalizer.normalize(f, x).astype(np.float32))
            obs_h = self.config.model.obs_horizon  # one observation repeated, as at an episode start
            out[f] = t[None, None].expand(1, obs_h, *t.shape).to(self.device)
        return out

    def _prefix(self, prefix: np.ndarray | None) -> torch.Tensor | None:
        if prefix is None:
            return None
        p = np.asarray(prefix, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != self.action_dim or not 0 <= p.shape[0] < self.horizon:
            raise ValueError(f"prefix must be (d, {self.action_dim}) with 0 <= d < "
                             f"{self.horizon}, got shape {p.shape}")
        if not np.all(np.isfinite(p)):
            raise ValueError("prefix contains NaN or inf")
        if p.shape[0] == 0:
            return None
        norm = self.normalizer.normalize("action", p).astype(np.float32)
        return torch.from_numpy(norm)[None].to(self.device)

    def predict(self, obs: dict[str, np.ndarray], prefix: np.ndarray | None = None,
                seed: int | None = None) -> np.ndarray:
        """obs: one step in real units -> (horizon, action_dim) float32 in real units."""
        tensors = self._obs_tensors(obs)
        pre = self._prefix(prefix)
        gen = None
        if seed is not None:
            gen = torch.Generator(device=self.device).manual_seed(int(seed))
        with torch.inference_mode():
            model = self._onnx if self._onnx is not None else self.policy
            norm = model.sample(tensors, pre, generator=gen)[0].double().cpu().numpy()
        actions = self.normalizer.unnormalize("action", norm).astype(np.float32)
        if pre is not None:
            actions[: pre.shape[1]] = np.asarray(prefix, dtype=np.float32)
        return actions

    def zero_observation(self) -> dict[str, np.ndarray]:
        """An observation of zeros of the right shapes and dtypes (for warm-up and tests)."""
        out = {}
        for f in self.obs_fields:
            dtype = np.uint8 if f.startswith("rgb_") else (
                np.uint16 if f.startswith("depth_") else np.float32)
            out[f] = np.zeros(self._shapes[f], dtype=dtype)
        return out

    def _check_observation(self) -> dict[str, np.ndarray]:
        """Zeros with noise images: an input that exercises every camera's weights."""
        rng = np.random.default_rng(0)
        obs = self.zero_observation()
        for f, x in obs.items():
            if f.startswith("rgb_"):
                obs[f] = rng.integers(0, 256, size=x.shape, dtype=np.uint8)
        return obs

    def warmup(self) -> None:
        self.predict(self.zero_observation(), seed=0)
