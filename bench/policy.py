"""Benchmark of hato_policy on this machine's CPU (or CUDA where present), for both presets.

- training samples/s: forward, backward, AdamW step and EMA update on batches of 64 (median
  step time over the timed steps), all modalities, three cameras;
- data-loader samples/s alone: the cpu-small DataLoader (its configured workers) reading and
  resizing 240x320 images of three cameras from a built dataset, to show it is not the
  bottleneck;
- inference latency of one chunk through PolicyRunner.predict: 15 denoising steps, batch 1,
  all modalities, three cameras (median).

Last line: {"train_samples_per_s_small", "train_samples_per_s_paper",
"loader_samples_per_s_small", "infer_ms_small", "infer_ms_paper"} plus the conditions.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch


def train_rate(cfg, batch: dict, dims: dict, steps: int) -> float:
    from hato_policy.ema import EMA
    from hato_policy.model.policy import DiffusionPolicy

    policy = DiffusionPolicy(cfg, dims)
    ema = EMA(policy)
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-4)
    times = []
    for i in range(steps + 1):  # the first step warms up allocators and kernels
        t0 = time.perf_counter()
        loss = policy(batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        ema.update(policy)
        if i:
            times.append(time.perf_counter() - t0)
    return batch["action"].shape[0] / statistics.median(times)


def loader_rate(cfg, data, batches: int) -> float:
    from hato_policy.train import make_dataset
    from torch.utils.data import DataLoader

    ds = make_dataset(cfg, data, data.episode_ids("train"))
    loader = DataLoader(ds, batch_size=64, shuffle=True, num_workers=cfg.train.num_workers,
                        drop_last=True, persistent_workers=cfg.train.num_workers > 0)
    it = iter(loader)
    next(it)  # worker start-up is not throughput
    n, t0 = 0, time.perf_counter()
    for _ in range(batches):
        try:
            b = next(it)
        except StopIteration:
            it = iter(loader)
            b = next(it)
        n += b["action"].shape[0]
    return n / (time.perf_counter() - t0)


def infer_ms(cfg, data, dims: dict, tmp: Path, runs: int) -> float:
    from hato_policy.layout import dataset_layout
    from hato_policy.model.policy import DiffusionPolicy
    from hato_policy.runner import PolicyRunner

    from hato_policy import checkpoint

    policy = DiffusionPolicy(cfg, dims)
    path = checkpoint.save(tmp / f"ck-{cfg.preset}", config=cfg, lowdim_dims=dims,
                           ema_model=policy, normalizer=data.normalizer,
                           dataset=dataset_layout(cfg, data), step=0)
    runner = PolicyRunner.from_checkpoint(path)
    obs = {f: np.asarray(data.arrays[f][0]) for f in runner.obs_fields}
    runner.warmup()
    times = []
    for i in range(runs):
        t0 = time.perf_counter()
        runner.predict(obs, seed=i)
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps-small", type=int, default=10)
    ap.add_argument("--steps-paper", type=int, default=2)
    ap.add_argument("--loader-batches", type=int, default=20)
    ap.add_argument("--infer-runs", type=int, default=20)
    ap.add_argument("--threads", type=int, help="torch threads (default: free cores)")
    ap.add_argument("--presets", default="small,paper", help="which presets to measure "
                    "(the other's fields are null)")
    args = ap.parse_args()

    from hato_policy.config import load_config
    from hato_policy.layout import lowdim_dims
    from hato_policy.train import _collate, make_dataset, training_threads

    from hato.data import synthetic
    from hato.data.dataset import load

    torch.set_num_threads(training_threads(args.threads))
    torch.manual_seed(0)
    out: dict = {f"{k}_{p}": None for p in ("small", "paper")
                 for k in ("train_samples_per_s", "infer_ms")}
    out["loader_samples_per_s_small"] = None
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        root = synthetic.write_mapped_dataset(tmp / "ds", episodes=8, steps=40,
                                              image_size=(240, 320))
        data = load(root)
        for name in args.presets.split(","):
            cfg = load_config("cpu-small" if name == "small" else "paper")
            dims = lowdim_dims(cfg, data)
            ds = make_dataset(cfg, data, data.episode_ids("train"))
            batch = _collate(ds, range(64))
            steps = args.steps_small if name == "small" else args.steps_paper
            out[f"train_samples_per_s_{name}"] = round(train_rate(cfg, batch, dims, steps), 1)
            if name == "small":
                out["loader_samples_per_s_small"] = round(
                    loader_rate(cfg, data, args.loader_batches), 1)
            out[f"infer_ms_{name}"] = round(infer_ms(cfg, data, dims, tmp,
                                                     args.infer_runs if name == "small"
                                                     else max(3, args.infer_runs // 4)), 1)
            print(json.dumps({name: {k: v for k, v in out.items() if k.endswith(name)},
                              "load_avg_1min": round(os.getloadavg()[0], 1)}),
                  flush=True)
    out.update({"device": "cuda" if torch.cuda.is_available() else "cpu",
                "threads": torch.get_num_threads(), "cores": os.cpu_count(),
                "load_avg_1min": round(os.getloadavg()[0], 1), "batch": 64})
    print(json.dumps(out))


if __name__ == "__main__":
    main()
