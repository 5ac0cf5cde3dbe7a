"""What a model reads from a dataset: its fields and their shapes, checked before training.

The layout is stored in every checkpoint, so a checkpoint meets a dataset (to resume, or for
``hato eval mse``) only when cameras, image size, action layout and field shapes agree.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from hato.data.dataset import HatoData
from hato_policy.config import PolicyConfig


def check_fields(config: PolicyConfig, data: HatoData) -> None:
    """The modality set's fields exist in the dataset (or a clear error naming what is missing)."""
    need = config.model.obs_fields()
    missing = [f for f in need if f not in data.arrays]
    if missing:
        raise ValueError(f"model.modality {config.model.modality!r} needs fields {missing}, "
                         f"which dataset {data.root} does not have (it has cameras "
                         f"{data.cameras} and fields {sorted(data.meta['fields'])})")
    if config.model.action_dim != data.arrays["action"].shape[1]:
        raise ValueError(f"model.action_dim {config.model.action_dim} != the dataset's "
                         f"{data.arrays['action'].shape[1]}")


def lowdim_dims(config: PolicyConfig, data: HatoData) -> dict[str, int]:
    return {f: int(data.arrays[f].shape[1]) for f in config.model.lowdim_inputs}


def dataset_layout(config: PolicyConfig, data: HatoData,
                   train_episodes: Sequence[int] = ()) -> dict[str, Any]:
    """The dataset facts a checkpoint keeps: layout (checked) and provenance (reported)."""
    episodes = [data.episodes[e] for e in train_episodes]
    tasks = {e.get("task") for e in data.episodes if e.get("task")}
    return {
        "cameras": list(data.cameras),
        "image_size": list(data.meta["image_size"]),
        "rate_hz": float(data.meta["rate_hz"]),
        "action_layout": data.meta["action_layout"],
        "fields": {f: list(data.arrays[f].shape[1:])
                   for f in [*config.model.obs_fields(), "action"]},
        "task": tasks.pop() if len(tasks) == 1 else None,
        "train_episodes": [int(e) for e in train_episodes],
        "train_seeds": sorted({int(e["seed"]) for e in episodes if e.get("seed") is not None}),
        "root_name": data.root.name,
        "source_image_size": source_image_size(data.episodes),
    }


def source_image_size(episodes: Sequence[Mapping[str, Any]]) -> dict[str, list[int]]:
    """Camera -> the [H, W] its images were recorded at (the most common over the episodes):
    a deployment renders or captures at that size and resizes as the dataset did, so the
    network sees the same kind of pixels it was trained on."""
    from collections import Counter

    seen: dict[str, Counter] = {}
    for e in episodes:
        for cam, hw in (e.get("source_image_size") or {}).items():
            seen.setdefault(cam, Counter())[tuple(int(v) for v in hw)] += 1
    return {cam: list(c.most_common(1)[0][0]) for cam, c in seen.items()}
