"""The paper's normalisation: per-dimension min/max of the training split mapped to [-1, 1].

Exceptions (FACTS, section 1): hand joint positions use the fixed range 0..HAND_UPPER_DEG and hand
actions the fixed range 0..1 (they are already degrees / HAND_UPPER_DEG); images keep raw values.
The same :class:`Normalizer` is stored with the dataset (``stats.json``) and, through
:meth:`Normalizer.state_dict`, with every checkpoint, so training and deployment agree.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hato import rig

# Dimensions whose range is (nearly) constant in the data are widened so they map to 0, not NaN.
MIN_RANGE = 1e-6
LOWDIM_FIELDS = ("eef_pose", "hand_joints", "touch", "arm_joints", "action")


def fixed_ranges() -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(min, max, mask-of-fixed-dims) for fields with paper-fixed ranges."""
    hand_lo = np.tile(rig.HAND_LOWER_DEG, 2)
    hand_hi = np.tile(rig.HAND_UPPER_DEG, 2)
    act_lo = np.zeros(rig.ACTION_DIM)
    act_hi = np.zeros(rig.ACTION_DIM)
    act_mask = np.zeros(rig.ACTION_DIM, dtype=bool)
    for name, sl in rig.action_slices().items():
        if name.endswith("_hand"):
            act_hi[sl] = 1.0
            act_mask[sl] = True
    return {
        "hand_joints": (hand_lo, hand_hi, np.ones(2 * rig.HAND_DOF, dtype=bool)),
        "action": (act_lo, act_hi, act_mask),
    }


class Normalizer:
    """Affine maps of each low-dimensional field to and from [-1, 1]."""

    def __init__(self, stats: Mapping[str, Mapping[str, Any]]) -> None:
        self.stats: dict[str, dict[str, np.ndarray]] = {}
        for field, s in stats.items():
            lo = np.asarray(s["min"], dtype=np.float64)
            hi = np.asarray(s["max"], dtype=np.float64)
            if lo.shape != hi.shape or lo.ndim != 1:
                raise ValueError(f"{field}: min/max must be 1-D and of equal length")
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
                raise ValueError(f"{field}: min/max contain NaN or inf")
            if np.any(hi < lo):
                raise ValueError(f"{field}: max below min")
            fixed = np.asarray(s.get("fixed", np.zeros(lo.shape, bool)), dtype=bool)
            self.stats[field] = {"min": lo, "max": hi, "fixed": fixed}
        self._scale: dict[str, np.ndarray] = {}
        self._offset: dict[str, np.ndarray] = {}
        for field, s in self.stats.items():
            lo, hi = s["min"].copy(), s["max"].copy()
            flat = (hi - lo) < MIN_RANGE
            lo[flat] -= 1.0
            hi[flat] += 1.0
            self._scale[field] = 2.0 / (hi - lo)
            self._offset[field] = -1.0 - lo * self._scale[field]

    @classmethod
    def compute(cls, arrays: Mapping[str, np.ndarray]) -> Normalizer:
        """Statistics of (N, D) training arrays, with the paper's fixed hand ranges applied."""
        fixed = fixed_ranges()
        stats: dict[str, dict[str, Any]] = {}
        for field, x in arrays.items():
            x = np.asarray(x, dtype=np.float64)
            if x.ndim != 2 or x.shape[0] == 0:
                raise ValueError(f"{field}: need a non-empty (N, D) array, got shape {x.shape}")
            if not np.all(np.isfinite(x)):
                raise ValueError(f"{field}: training data contain NaN or inf")
            lo, hi = x.min(axis=0), x.max(axis=0)
            mask = np.zeros(x.shape[1], dtype=bool)
            if field in fixed:
                flo, fhi, mask = fixed[field]
                if flo.shape[0] != x.shape[1]:
                    raise ValueError(f"{field}: expected {flo.shape[0]} dims, got {x.shape[1]}")
                lo = np.where(mask, flo, lo)
                hi = np.where(mask, fhi, hi)
            stats[field] = {"min": lo, "max": hi, "fixed": mask}
        return cls(stats)

    @property
    def fields(self) -> list[str]:
        return list(self.stats)

    def _params(self, field: str, x: Any) -> tuple[Any, Any]:
        if field not in self.stats:
            raise KeyError(f"no normalisation statistics for field {field!r}")
        scale, offset = self._scale[field], self._offset[field]
        if x.shape[-1] != scale.shape[0]:
            raise ValueError(f"{field}: last dimension {x.shape[-1]} != {scale.shape[0]}")
        try:
            import torch

            if isinstance(x, torch.Tensor):
                return (torch.as_tensor(scale, dtype=x.dtype, device=x.device),
                        torch.as_tensor(offset, dtype=x.dtype, device=x.device))
        except ImportError:  # torch is optional for numpy users
            pass
        dtype = x.dtype if np.issubdtype(np.asarray(x).dtype, np.floating) else np.float64
        return scale.astype(dtype), offset.astype(dtype)

    def normalize(self, field: str, x: Any) -> Any:
        """Raw units -> [-1, 1] (values outside the training range map outside it)."""
        scale, offset = self._params(field, x)
        return x * scale + offset

    def unnormalize(self, field: str, x: Any) -> Any:
        """[-1, 1] -> raw units (e.g. a policy's predicted action back to rad and 0..1)."""
        scale, offset = self._params(field, x)
        return (x - offset) / scale

    def state_dict(self) -> dict[str, dict[str, list]]:
        return {f: {k: v.tolist() for k, v in s.items()} for f, s in self.stats.items()}

    @classmethod
    def from_state_dict(cls, state: Mapping[str, Mapping[str, Any]]) -> Normalizer:
        return cls(state)

    def save(self, path: Path | str) -> None:
        Path(path).write_text(json.dumps(self.state_dict(), indent=1))

    @classmethod
    def load(cls, path: Path | str) -> Normalizer:
        return cls(json.loads(Path(path).read_text()))
