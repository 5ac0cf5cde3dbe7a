"""ONNX Runtime backend: the policy's encoder and U-Net, same weights, less per-op overhead.

On a CPU the small model's time goes mostly to framework overhead per operator (GroupNorm, Mish
and convolutions on tiny tensors), which ONNX Runtime's fused graphs cut by about two thirds.
The denoising loop and the schedulers stay in :meth:`DiffusionPolicy.denoise`, so the sampler,
inpainting and seeding are the torch path's own.

The export (a few seconds) is cached as plain ONNX files under a key of the weights, the model
config, the input shapes and the torch version, in ``$HATO_ONNX_CACHE`` or
``$XDG_CACHE_HOME/hato/onnx`` (default ``~/.cache/hato/onnx``); each export is written beside
its final name and renamed into place, and only the :data:`CACHE_KEEP` most recently used stay. Sessions are checked against torch on one input before
use: anything that fails (no onnxruntime, an export error, a mismatch) raises
:class:`OnnxUnavailable`, and the runner falls back to torch with a log line.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

EXPORT_VERSION = 1  # bump when the exported graphs change
OPSET = 17
CHECK_ATOL = 1e-3  # torch vs ONNX Runtime on the check input (float32 reorderings: ~1e-6)
CACHE_KEEP = 8  # exports kept, most recently used first (every trained checkpoint adds one)
# Intra-op threads per session: the small model's operators are too small to split (one thread
# was faster than two in bench/policy.py), and the other core stays with the sim and drivers.
ONNX_THREADS = 1


class OnnxUnavailable(RuntimeError):
    """ONNX Runtime cannot serve this policy; the message says why."""


def cache_root() -> Path:
    if os.environ.get("HATO_ONNX_CACHE"):
        return Path(os.environ["HATO_ONNX_CACHE"]).expanduser()
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache").expanduser()
    return base / "hato" / "onnx"


class _Encoder(nn.Module):
    """The encoder over positional inputs (ONNX graphs take no dicts), in ``fields`` order."""

    def __init__(self, encoder: nn.Module, fields: Sequence[str]) -> None:
        super().__init__()
        self.encoder, self.fields = encoder, list(fields)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.encoder(dict(zip(self.fields, inputs, strict=True)))


def model_key(policy: nn.Module, obs: Mapping[str, torch.Tensor]) -> str:
    """Changes with any weight, the model config, an input shape or dtype, or the exporter."""
    h = hashlib.sha256()
    meta = {"v": EXPORT_VERSION, "opset": OPSET, "torch": torch.__version__,
            "model": policy.cfg.to_dict()["model"],
            "obs": {f: [list(t.shape), str(t.dtype)] for f, t in obs.items()}}
    h.update(json.dumps(meta, sort_keys=True).encode())
    for name, t in policy.state_dict().items():
        h.update(name.encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:24]


def export(policy: nn.Module, obs: Mapping[str, torch.Tensor], out: Path) -> None:
    """Write ``encoder.onnx`` and ``unet.onnx`` of ``policy`` (in eval mode) into ``out``;
    the policy is left in eval mode."""
    import onnx  # the exporter's own dependency too

    fields = list(obs)
    args = tuple(obs[f].contiguous() for f in fields)
    with torch.no_grad():
        cond = policy.encoder(dict(obs))
        x = torch.zeros(cond.shape[0], policy.horizon, policy.unet.in_dim)
        t = torch.zeros(cond.shape[0], dtype=torch.long)
    tmp = Path(tempfile.mkdtemp(prefix=".export-", dir=out.parent))
    try:
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")
            # The wrapper must be in eval mode: the exporter restores the wrapper's mode
            # afterwards, recursively, and a new module is in training mode (random crops).
            torch.onnx.export(_Encoder(policy.encoder, fields).eval(), args,
                              str(tmp / "encoder.onnx"),
                              input_names=fields, output_names=["cond"], opset_version=OPSET,
                              dynamo=False)
            torch.onnx.export(policy.unet, (x, t, cond), str(tmp / "unet.onnx"),
                              input_names=["x", "t", "cond"], output_names=["out"],
                              opset_version=OPSET, dynamo=False)
        for name in ("encoder.onnx", "unet.onnx"):  # a malformed graph must not be cached
            onnx.checker.check_model(str(tmp / name))
        try:
            tmp.rename(out)
        except OSError:  # another process exported the same model first
            if not (out / "unet.onnx").is_file():
                raise
    finally:
        policy.eval()
        shutil.rmtree(tmp, ignore_errors=True)


def prune(root: Path, keep: int) -> None:
    """Remove all but the ``keep`` most recently used exports under ``root``."""
    entries = sorted((p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")),
                     key=lambda p: p.stat().st_mtime, reverse=True)
    for old in entries[keep:]:
        shutil.rmtree(old, ignore_errors=True)


def _session(path: Path, threads: int) -> Any:
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = max(1, int(threads))
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    # No busy-waiting worker threads: the server shares its cores with the sim and the drivers.
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    so.log_severity_level = 3
    return ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])


def _np(t: torch.Tensor) -> np.ndarray:
    return np.ascontiguousarray(t.detach().cpu().numpy())


class OnnxPolicy:
    """Encoder and U-Net on ONNX Runtime for a CPU policy; ``sample`` as the policy's."""

    def __init__(self, policy: nn.Module, example_obs: Mapping[str, torch.Tensor],
                 threads: int | None = None, cache: Path | None = None) -> None:
        try:
            import onnxruntime  # noqa: F401
        except ImportError as e:
            raise OnnxUnavailable(f"onnxruntime is not installed ({e})") from e
        if policy.training:
            raise OnnxUnavailable("the policy must be in eval mode (centre crops)")
        self.policy = policy
        self.fields = list(example_obs)
        threads = ONNX_THREADS if threads is None else threads
        self.path = (cache or cache_root()) / model_key(policy, example_obs)
        try:
            if not (self.path / "unet.onnx").is_file():
                self.path.parent.mkdir(parents=True, exist_ok=True)
                export(policy, example_obs, self.path)
                prune(self.path.parent, keep=CACHE_KEEP)
            else:
                os.utime(self.path)  # most recently used
            self._enc = _session(self.path / "encoder.onnx", threads)
            self._unet = _session(self.path / "unet.onnx", threads)
        except Exception as e:  # noqa: BLE001 - any failure here means: serve with torch
            raise OnnxUnavailable(f"ONNX export or session failed: {type(e).__name__}: {e}"
                                  ) from e
        self._check(example_obs)

    def encode(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        out = self._enc.run(None, {f: _np(obs[f]) for f in self.fields})[0]
        return torch.from_numpy(out)

    def unet(self, x: torch.Tensor, t: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        feeds = {"x": _np(x), "t": _np(t.to(torch.long)), "cond": _np(cond)}
        return torch.from_numpy(self._unet.run(None, feeds)[0])

    def sample(self, obs: Mapping[str, torch.Tensor], prefix: torch.Tensor | None = None,
               generator: torch.Generator | None = None) -> torch.Tensor:
        return self.policy.denoise(self.encode(obs), prefix, generator, net=self.unet)

    def _check(self, obs: Mapping[str, torch.Tensor]) -> None:
        """Both graphs must reproduce torch on ``obs`` (a stale or broken export must not
        serve)."""
        try:
            with torch.no_grad():
                cond = self.policy.encoder(dict(obs))
                x = torch.randn(cond.shape[0], self.policy.horizon, self.policy.unet.in_dim,
                                generator=torch.Generator().manual_seed(0))
                t = torch.full((cond.shape[0],), 50, dtype=torch.long)
                ref = self.policy.unet(x, t, cond)
            err = max(float((self.encode(obs) - cond).abs().max()),
                      float((self.unet(x, t, cond) - ref).abs().max()))
        except Exception as e:  # noqa: BLE001
            raise OnnxUnavailable(f"ONNX Runtime check run failed: {type(e).__name__}: {e}"
                                  ) from e
        if not err <= CHECK_ATOL:
            raise OnnxUnavailable(f"ONNX Runtime differs from torch by {err:.3g} "
                                  f"(> {CHECK_ATOL}) in {self.path}")
