"""Offline evaluation of a checkpoint on a dataset split: the paper's ActionMSE."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hato.data.dataset import load
from hato_policy import checkpoint
from hato_policy.layout import check_fields, dataset_layout
from hato_policy.runner import pick_device
from hato_policy.train import (
    _collate,
    action_mse,
    eval_indices,
    make_dataset,
    masked_mse,
    mean_chunk,
)


def evaluate_mse(ckpt_path: Path | str, dataset_dir: Path | str, split: str = "test",
                 samples: int = 512, device: str = "auto") -> dict[str, Any]:
    ck = checkpoint.load(ckpt_path)
    data = load(dataset_dir)
    check_fields(ck.config, data)
    diffs = checkpoint.dataset_mismatch(ck.dataset, dataset_layout(ck.config, data))
    if diffs:
        raise ValueError(f"checkpoint {ck.path} does not fit dataset {data.root}: "
                         f"{'; '.join(diffs)}")
    episodes = data.episode_ids(split)
    if not episodes:
        raise ValueError(f"dataset {data.root} has no {split!r} episodes")
    same = data.root.name == ck.dataset.get("root_name")
    trained = ck.dataset.get("train_episodes", []) if same else []
    overlap = sorted(set(episodes) & set(trained))
    if split != "train" and overlap:
        raise ValueError(f"episodes {overlap} of split {split!r} were trained on")
    ds = make_dataset(ck.config, data, episodes)
    ds.normalizer = ck.normalizer  # the model's own units
    batch = _collate(ds, eval_indices(len(ds), samples))
    dev = pick_device(device)
    policy = ck.build_policy().to(dev)
    mse = action_mse(policy, batch, dev)
    # The baseline: the mean chunk of what the model was trained on (this dataset's training
    # split when the checkpoint comes from another dataset).
    train_ds = make_dataset(ck.config, data, trained or data.episode_ids("train"))
    train_ds.normalizer = ck.normalizer
    base = masked_mse(mean_chunk(train_ds).expand_as(batch["action"]), batch["action"],
                      batch["action_is_pad"])
    return {"action_mse": mse, "baseline_mean_mse": base, "split": split,
            "episodes": len(episodes), "samples": int(batch["action"].shape[0]),
            "checkpoint_step": ck.step, "modality": ck.config.model.modality}
