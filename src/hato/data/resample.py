"""Sampling asynchronous topics on a common clock, and pose conversions for the dataset.

The paper's data are 10 Hz steps; topics arrive at their own rates. For every tick the dataset
takes the latest message at or before it (never a future one, so no step sees information that
did not exist yet at that time).
"""

from __future__ import annotations

import numpy as np


def make_ticks(start_ns: int, end_ns: int, rate_hz: float) -> np.ndarray:
    """Ticks ``start, start + 1/rate, ...`` up to and including ``end`` (int64 ns)."""
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise ValueError(f"sampling rate must be a positive number, got {rate_hz}")
    if end_ns < start_ns:
        return np.zeros(0, dtype=np.int64)
    period = 1e9 / rate_hz
    n = int(np.floor((end_ns - start_ns) / period + 1e-9)) + 1
    return (start_ns + np.round(np.arange(n) * period)).astype(np.int64)


def latest_at_or_before(stamps: np.ndarray, ticks: np.ndarray) -> np.ndarray:
    """Index of the last stamp <= each tick (-1 where no message came yet). Stamps sorted."""
    stamps = np.asarray(stamps, dtype=np.int64)
    if stamps.size > 1 and np.any(np.diff(stamps) < 0):
        raise ValueError("timestamps must be sorted")
    return np.searchsorted(stamps, np.asarray(ticks, dtype=np.int64), side="right") - 1


def quat_to_rotvec(q: np.ndarray) -> np.ndarray:
    """Axis-angle vectors (..., 3) from quaternions (..., 4) in ROS order x, y, z, w."""
    q = np.asarray(q, dtype=np.float64)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm < 1e-9) or not np.all(np.isfinite(q)):
        raise ValueError("quaternion with zero norm or non-finite values")
    q = q / norm
    q = np.where(q[..., 3:4] < 0, -q, q)  # shortest rotation, angle in [0, pi]
    v, w = q[..., :3], q[..., 3]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, w)
    small = s < 1e-8
    scale = np.where(small, 2.0 / np.where(w == 0, 1.0, w), angle / np.where(small, 1.0, s))
    return v * scale[..., None]


def rotvec_to_quat(r: np.ndarray) -> np.ndarray:
    """Inverse of :func:`quat_to_rotvec` (x, y, z, w)."""
    r = np.asarray(r, dtype=np.float64)
    angle = np.linalg.norm(r, axis=-1)
    half = angle / 2.0
    small = angle < 1e-8
    k = np.where(small, 0.5, np.sin(half) / np.where(small, 1.0, angle))
    return np.concatenate([r * k[..., None], np.cos(half)[..., None]], axis=-1)
