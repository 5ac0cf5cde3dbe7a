"""Reading a built dataset: memory-mapped fields, episode index, split, and a PyTorch Dataset.

A sample follows diffusion policy's convention: ``obs_horizon`` observations ending at step t
(earlier steps repeat the episode's first one) and ``horizon`` actions starting at step t (steps
past the episode's end repeat its last action, flagged in ``action_is_pad``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hato.data.build import FORMAT, FORMAT_VERSION, LOWDIM, open_arrays
from hato.data.normalize import Normalizer


@dataclass
class HatoData:
    """A built dataset opened read-only: ``arrays[field]`` is (num_steps, ...) memory-mapped."""

    root: Path
    meta: dict[str, Any]
    arrays: dict[str, np.ndarray]
    normalizer: Normalizer
    split: dict[str, Any]

    @property
    def episodes(self) -> list[dict[str, Any]]:
        return self.meta["episodes"]

    @property
    def cameras(self) -> list[str]:
        return self.meta["cameras"]

    def __getstate__(self) -> dict[str, Any]:
        """Pickle without the arrays (DataLoader workers re-map the files, never copy them)."""
        state = dict(self.__dict__)
        state["arrays"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        specs = {f: (tuple(s["shape"]), s["dtype"]) for f, s in self.meta["fields"].items()}
        self.arrays = open_arrays(self.root, specs, self.meta["num_steps"])

    def rows_of(self, episode_ids: Sequence[int]) -> np.ndarray:
        """Absolute step indices of the given episodes."""
        parts = [np.arange(self.episode_slice(e).start, self.episode_slice(e).stop)
                 for e in episode_ids]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)

    def compute_normalizer(self, episode_ids: Sequence[int]) -> Normalizer:
        """Statistics of other episodes than the stored training split (e.g. a subset)."""
        rows = self.rows_of(episode_ids)
        if rows.size == 0:
            raise ValueError("no steps in the given episodes")
        fields = [f for f in (*LOWDIM, "action") if f in self.arrays]
        return Normalizer.compute({f: np.asarray(self.arrays[f][rows]) for f in fields})

    def episode_slice(self, i: int) -> slice:
        e = self.episodes[i]
        return slice(e["start"], e["start"] + e["length"])

    def episode_ids(self, split: str = "train", subset: int | None = None) -> list[int]:
        """Episode indices of "train", "test" or "all"; ``subset`` picks a nested train subset."""
        if split == "all":
            if subset is not None:
                raise ValueError("subset applies to the train split only")
            return list(range(len(self.episodes)))
        if split not in ("train", "test"):
            raise ValueError(f"split must be 'train', 'test' or 'all', got {split!r}")
        if subset is None:
            return list(self.split[split])
        if split != "train":
            raise ValueError("subset applies to the train split only")
        order = self.split["train_order"]
        if not 0 < subset <= len(order):
            raise ValueError(f"subset {subset} outside 1..{len(order)} training episodes")
        return sorted(order[:subset])


def load(root: Path | str) -> HatoData:
    """Open a dataset directory written by ``hato dataset build``."""
    root = Path(root)
    meta_path = root / "meta.json"
    if not meta_path.is_file():
        raise FileNotFoundError(f"{root}: no meta.json (not a dataset, or its build did not "
                                "finish)")
    meta = json.loads(meta_path.read_text())
    if meta.get("format") != FORMAT or meta.get("version") != FORMAT_VERSION:
        raise ValueError(f"{root}: not a {FORMAT} v{FORMAT_VERSION} dataset")
    specs = {f: (tuple(s["shape"]), s["dtype"]) for f, s in meta["fields"].items()}
    arrays = open_arrays(root, specs, meta["num_steps"])
    normalizer = Normalizer.load(root / "stats.json")
    split = json.loads((root / "split.json").read_text())
    return HatoData(root, meta, arrays, normalizer, split)


def resize_image(x: np.ndarray, size: Sequence[int] | None) -> np.ndarray:
    """Images (..., H, W, 3) uint8 or (..., H, W) depth to (H', W') = ``size``.

    RGB uses area averaging, depth nearest neighbour (averaging would invent depths between a
    near and a far surface). ``None`` or the same size returns the input unchanged. Training
    (``HatoDataset(image_size=...)``) and deployment use this one function.
    """
    import cv2

    depth = x.dtype != np.uint8 or x.shape[-1] != 3
    hw = x.shape[-2:] if depth else x.shape[-3:-1]
    if size is None or tuple(hw) == tuple(size):
        return x
    h, w = int(size[0]), int(size[1])
    interp = cv2.INTER_NEAREST if depth else cv2.INTER_AREA
    flat = x.reshape(-1, *x.shape[-2:]) if depth else x.reshape(-1, *x.shape[-3:])
    out = np.stack([cv2.resize(img, (w, h), interpolation=interp) for img in flat])
    return out.reshape(*x.shape[:-2], h, w) if depth else out.reshape(*x.shape[:-3], h, w, 3)


def default_obs_fields(data: HatoData) -> list[str]:
    """The paper's policy inputs: EEF poses, hand joints, touch and every RGB camera."""
    wanted = ["eef_pose", "hand_joints", "touch"] + [f"rgb_{c}" for c in data.cameras]
    return [f for f in wanted if f in data.arrays]


try:
    import torch
    from torch.utils.data import Dataset as _TorchDataset
except ImportError:  # pragma: no cover - torch is a project dependency
    torch = None  # type: ignore[assignment]
    _TorchDataset = object  # type: ignore[assignment,misc]


class HatoDataset(_TorchDataset):  # type: ignore[misc]
    """Observation / action-chunk samples over the chosen episodes.

    ``__getitem__`` returns ``{"obs": {field: tensor}, "action": (horizon, 24) float32,
    "action_is_pad": (horizon,) bool, "episode": int, "step": int}``. Low-dimensional obs are
    (obs_horizon, D) float32, normalised to [-1, 1] when ``normalize``; images keep raw values:
    ``rgb_<cam>`` (obs_horizon, 3, H, W) uint8, ``depth_<cam>`` (obs_horizon, 1, H, W) float32
    millimetres. Actions are normalised when ``normalize``.
    """

    def __init__(
        self,
        root: Path | str | HatoData,
        split: str = "train",
        subset: int | None = None,
        horizon: int = 16,
        obs_horizon: int = 1,
        obs_fields: Sequence[str] | None = None,
        normalize: bool = True,
        normalizer: Normalizer | None = None,
        episodes: Sequence[int] | None = None,
        image_size: Sequence[int] | None = None,
    ) -> None:
        if torch is None:
            raise ImportError("HatoDataset needs torch")
        if horizon < 1 or obs_horizon < 1:
            raise ValueError("horizon and obs_horizon must be >= 1")
        self.data = root if isinstance(root, HatoData) else load(root)
        self.horizon = int(horizon)
        self.obs_horizon = int(obs_horizon)
        self.obs_fields = list(obs_fields) if obs_fields else default_obs_fields(self.data)
        missing = [f for f in self.obs_fields if f not in self.data.arrays]
        if missing:
            raise KeyError(f"fields {missing} not in this dataset ({sorted(self.data.arrays)})")
        self.normalize = normalize
        self.image_size = tuple(image_size) if image_size is not None else None
        self.normalizer = normalizer or self.data.normalizer
        self.episode_ids = (list(episodes) if episodes is not None
                            else self.data.episode_ids(split, subset))
        if not self.episode_ids:
            raise ValueError(f"split {split!r} has no episodes")
        rows, ep_start, ep_end = [], [], []
        for e in self.episode_ids:
            sl = self.data.episode_slice(e)
            rows.append(np.arange(sl.start, sl.stop))
            ep_start.append(np.full(sl.stop - sl.start, sl.start))
            ep_end.append(np.full(sl.stop - sl.start, sl.stop))
        self._rows = np.concatenate(rows)
        self._first = np.concatenate(ep_start)
        self._end = np.concatenate(ep_end)
        self._episode_of = self.data.arrays["episode_index"]

    def __len__(self) -> int:
        return int(self._rows.size)

    def rows(self) -> np.ndarray:
        """Absolute step indices of every sample (e.g. to compute subset statistics)."""
        return self._rows

    def __getitem__(self, i: int) -> dict[str, Any]:
        if not -len(self) <= i < len(self):
            raise IndexError(i)
        t = int(self._rows[i])
        first, end = int(self._first[i]), int(self._end[i])
        obs_idx = np.clip(np.arange(t - self.obs_horizon + 1, t + 1), first, end - 1)
        act_idx = np.arange(t, t + self.horizon)
        pad = act_idx >= end
        act_idx = np.minimum(act_idx, end - 1)
        obs: dict[str, Any] = {}
        for f in self.obs_fields:
            x = np.asarray(self.data.arrays[f][obs_idx])
            if f in LOWDIM:
                x = x.astype(np.float32)
                if self.normalize:
                    x = self.normalizer.normalize(f, x).astype(np.float32)
                obs[f] = torch.from_numpy(np.ascontiguousarray(x))
            elif f.startswith("rgb_"):
                x = resize_image(x, self.image_size)
                obs[f] = torch.from_numpy(np.ascontiguousarray(x.transpose(0, 3, 1, 2)))
            elif f.startswith("depth_"):
                obs[f] = torch.from_numpy(resize_image(x, self.image_size).astype(np.float32)[:, None])
            else:
                obs[f] = torch.from_numpy(np.ascontiguousarray(x))
        action = np.asarray(self.data.arrays["action"][act_idx], dtype=np.float32)
        if self.normalize:
            action = self.normalizer.normalize("action", action).astype(np.float32)
        return {
            "obs": obs,
            "action": torch.from_numpy(np.ascontiguousarray(action)),
            "action_is_pad": torch.from_numpy(pad),
            "episode": int(self._episode_of[t]),
            "step": t - first,
        }
