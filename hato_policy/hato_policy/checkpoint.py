"""Checkpoints: safetensors weights, a JSON config and the normalisation statistics; no pickles.

A checkpoint directory holds::

    model.safetensors        EMA weights (what evaluation and deployment load)
    config.json              the PolicyConfig, input dimensions, the dataset layout, step, metrics
    stats.json               the Normalizer (hato.data.normalize) the model was trained with
    train_state.safetensors  online weights and optimiser moments (for --resume)
    train_state.json         step, EMA step, optimiser hyper-parameters, curves so far

Directories are written beside the target and renamed into place, so a crash mid-write never
leaves a half checkpoint under the final name.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file
from torch import nn

from hato.data.normalize import Normalizer
from hato_policy.config import PolicyConfig

FORMAT = "hato-policy"
VERSION = 1


@dataclass
class Checkpoint:
    path: Path
    config: PolicyConfig
    lowdim_dims: dict[str, int]
    dataset: dict[str, Any]
    normalizer: Normalizer
    step: int
    metrics: dict[str, Any]

    def weights(self) -> dict[str, torch.Tensor]:
        return load_file(self.path / "model.safetensors")

    def build_policy(self) -> nn.Module:
        """The policy with the EMA weights loaded, in eval mode."""
        from hato_policy.model.policy import DiffusionPolicy

        policy = DiffusionPolicy(self.config, self.lowdim_dims)
        load_weights(policy, self.weights(), f"{self.path}/model.safetensors")
        return policy.eval()


def resolve(path: Path | str) -> Path:
    """A checkpoint directory, or a training run directory holding ``checkpoint/``."""
    path = Path(path)
    if (path / "config.json").is_file():
        return path
    if (path / "checkpoint" / "config.json").is_file():
        return path / "checkpoint"
    raise FileNotFoundError(f"{path}: not a checkpoint (no config.json, nor checkpoint/config.json)")


def load_weights(model: nn.Module, tensors: Mapping[str, torch.Tensor], where: str) -> None:
    """Load a state dict, naming every missing, unexpected or misshaped tensor."""
    own = model.state_dict()
    missing = sorted(set(own) - set(tensors))
    unexpected = sorted(set(tensors) - set(own))
    shapes = sorted(k for k in set(own) & set(tensors) if own[k].shape != tensors[k].shape)
    if missing or unexpected or shapes:
        raise ValueError(f"{where}: weights do not match the config: missing {missing[:5]}, "
                         f"unexpected {unexpected[:5]}, other shape {shapes[:5]}")
    model.load_state_dict(dict(tensors))


def save(path: Path | str, *, config: PolicyConfig, lowdim_dims: Mapping[str, int],
         ema_model: nn.Module, normalizer: Normalizer, dataset: Mapping[str, Any], step: int,
         metrics: Mapping[str, Any] | None = None, model: nn.Module | None = None,
         optimizer: torch.optim.Optimizer | None = None,
         train_state: Mapping[str, Any] | None = None) -> Path:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    save_file(_contiguous(ema_model.state_dict()), tmp / "model.safetensors")
    meta = {"format": FORMAT, "version": VERSION, "config": config.to_dict(),
            "lowdim_dims": dict(lowdim_dims), "dataset": dict(dataset), "step": int(step),
            "metrics": dict(metrics or {})}
    (tmp / "config.json").write_text(json.dumps(meta, indent=1))
    normalizer.save(tmp / "stats.json")
    if model is not None and optimizer is not None:
        tensors = {f"model.{k}": v for k, v in _contiguous(model.state_dict()).items()}
        opt = optimizer.state_dict()
        for idx, state in opt["state"].items():
            for name, value in state.items():
                tensors[f"optim.{idx}.{name}"] = torch.as_tensor(value).detach().clone()
        save_file(tensors, tmp / "train_state.safetensors")
        (tmp / "train_state.json").write_text(json.dumps(
            {"optimizer_groups": opt["param_groups"], **(train_state or {})}, indent=1))
    old = path.with_name(path.name + ".old")
    shutil.rmtree(old, ignore_errors=True)
    if path.exists():
        path.rename(old)
    tmp.rename(path)
    shutil.rmtree(old, ignore_errors=True)
    return path


def _contiguous(state: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k: v.detach().contiguous().cpu() for k, v in state.items()}


def load(path: Path | str) -> Checkpoint:
    path = resolve(path)
    meta = json.loads((path / "config.json").read_text())
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise ValueError(f"{path}: not a {FORMAT} v{VERSION} checkpoint")
    config = PolicyConfig.from_dict(meta["config"])
    if not (path / "stats.json").is_file():
        raise FileNotFoundError(f"{path}: no stats.json (normalisation statistics)")
    normalizer = Normalizer.load(path / "stats.json")
    dims = {k: int(v) for k, v in meta["lowdim_dims"].items()}
    check_stats(normalizer, config, dims, str(path / "stats.json"))
    return Checkpoint(path, config, dims, meta["dataset"], normalizer, int(meta["step"]),
                      meta.get("metrics", {}))


def check_stats(normalizer: Normalizer, config: PolicyConfig, dims: Mapping[str, int],
                where: str) -> None:
    """Every input and the action have statistics of the dimension the model expects."""
    want = {**{f: dims[f] for f in config.model.lowdim_inputs}, "action": config.model.action_dim}
    for f, n in want.items():
        if f not in normalizer.stats:
            raise ValueError(f"{where}: no statistics for {f!r} (has {normalizer.fields})")
        got = normalizer.stats[f]["min"].shape[0]
        if got != n:
            raise ValueError(f"{where}: statistics of {f!r} have {got} dims, the model {n}")


def load_train_state(path: Path | str, model: nn.Module, optimizer: torch.optim.Optimizer
                     ) -> dict[str, Any]:
    """Restore online weights and optimiser moments; returns train_state.json's content."""
    path = resolve(path)
    if not (path / "train_state.safetensors").is_file():
        raise FileNotFoundError(f"{path}: no train_state.safetensors, cannot resume")
    tensors = load_file(path / "train_state.safetensors")
    state = json.loads((path / "train_state.json").read_text())
    load_weights(model, {k[6:]: v for k, v in tensors.items() if k.startswith("model.")},
                 f"{path}/train_state.safetensors")
    opt_state: dict[int, dict[str, torch.Tensor]] = {}
    for k, v in tensors.items():
        if k.startswith("optim."):
            _, idx, name = k.split(".", 2)
            opt_state.setdefault(int(idx), {})[name] = v
    optimizer.load_state_dict({"state": opt_state, "param_groups": state["optimizer_groups"]})
    return state


def dataset_mismatch(saved: Mapping[str, Any], current: Mapping[str, Any]) -> list[str]:
    """What differs between two dataset layouts (see :func:`hato_policy.train.dataset_layout`)."""
    diffs = []
    for key in ("cameras", "image_size", "action_layout", "rate_hz"):
        if saved.get(key) != current.get(key):
            diffs.append(f"{key}: checkpoint {saved.get(key)} vs dataset {current.get(key)}")
    sf, cf = saved.get("fields", {}), current.get("fields", {})
    for f in sorted(set(sf)):
        if f not in cf:
            diffs.append(f"field {f!r}: in the checkpoint's dataset, missing from this one")
        elif sf[f] != cf[f]:
            diffs.append(f"field {f!r}: shape {sf[f]} in the checkpoint vs {cf[f]} here")
    return diffs
