"""Per-feature statistics in LeRobot v3.0's layout (``meta/stats.json`` and per episode).

Every feature gets min, max, mean, std (population), count (frames) and the quantiles q01, q10,
q50, q90 and q99 that LeRobot v3.0 writes. Vectors have one value per element. Camera features
have one per channel, shaped (C, 1, 1) as LeRobot stores them, in the units of the tensor a
LeRobot loader yields: colour scaled to 0..1, depth in millimetres. Unlike LeRobot, which samples
frames and averages per-episode quantiles, these are exact over every frame: integer images are
counted in per-channel histograms, which also makes the dataset totals exact sums.
"""

from __future__ import annotations

from typing import Any

import numpy as np

QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}


def vector_stats(x: np.ndarray) -> dict[str, np.ndarray]:
    """Stats of (frames, d) values (or (frames,) scalars, given shape (1,))."""
    x = np.asarray(x, dtype=np.float64)
    x = x.reshape(len(x), -1)
    out = {"min": x.min(axis=0), "max": x.max(axis=0), "mean": x.mean(axis=0),
           "std": x.std(axis=0), "count": np.array([len(x)])}
    for k, q in QUANTILES.items():
        out[k] = np.quantile(x, q, axis=0, method="inverted_cdf")
    return out


class ImageHistogram:
    """Per-channel value counts of uint8 colour or uint16 depth frames, added up as they come."""

    def __init__(self, channels: int, levels: int, scale: float) -> None:
        self.counts = np.zeros((channels, levels), dtype=np.int64)
        self.frames = 0
        self.scale = scale

    def add(self, frames: np.ndarray) -> None:
        """frames: (n, H, W, C) or (n, H, W) for one channel."""
        x = frames.reshape(len(frames), -1, self.counts.shape[0])
        for c in range(self.counts.shape[0]):
            self.counts[c] += np.bincount(x[..., c].ravel(), minlength=self.counts.shape[1])
        self.frames += len(frames)

    def merge(self, other: ImageHistogram) -> None:
        self.counts += other.counts
        self.frames += other.frames

    def stats(self) -> dict[str, np.ndarray]:
        levels = np.arange(self.counts.shape[1], dtype=np.float64)
        n = self.counts.sum(axis=1).astype(np.float64)
        mean = (self.counts * levels).sum(axis=1) / n
        var = (self.counts * (levels[None] - mean[:, None]) ** 2).sum(axis=1) / n
        cdf = np.cumsum(self.counts, axis=1)
        out = {"min": np.argmax(self.counts > 0, axis=1).astype(np.float64),
               "max": (self.counts.shape[1] - 1
                       - np.argmax(self.counts[:, ::-1] > 0, axis=1)).astype(np.float64),
               "mean": mean, "std": np.sqrt(var)}
        for k, q in QUANTILES.items():
            out[k] = np.array([np.searchsorted(cdf[c], q * n[c]) for c in range(len(n))],
                              dtype=np.float64)
        out = {k: (v * self.scale).reshape(-1, 1, 1) for k, v in out.items()}
        out["count"] = np.array([self.frames])
        return out


def to_json(stats: dict[str, np.ndarray]) -> dict[str, Any]:
    """Lists (count as integers) for json.dump and parquet."""
    return {k: (v.astype(np.int64) if k == "count" else v).tolist() for k, v in stats.items()}
