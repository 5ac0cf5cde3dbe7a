"""Benchmark of hato_policy on this machine's CPU (or CUDA where present), for both presets.

- training samples/s: forward, backward, AdamW step and EMA update on batches of 64 (median
  step time over the timed steps), all modalities, three cameras;
- data-loader samples/s alone: the cpu-small DataLoader (its configured workers) reading and
  resizing 240x320 images of three cameras from a built dataset, to show it is not the
  bottleneck;
- inference latency of one chunk through PolicyRunner.predict, batch 1, all modalities, three
  cameras (median): the reference path (15 DDPM steps on torch; the paper preset's default)
  and, for cpu-small, its default path (the preset's sampler and steps on the server's default
  backend) and that sampler on torch (to separate the two levers), and the default path with
  two ONNX Runtime threads instead of its one (the thread choice), timed in turns on the same
  observation after the same warm-up;
- with ``--mse-steps N``: held-out ActionMSE of a cpu-small model (no vision) trained N steps
  on the synthetic mapped dataset, for each sampler / step count (3 seeds, mean).

Last line: {"train_samples_per_s_small", "train_samples_per_s_paper",
"loader_samples_per_s_small", "infer_ms_small", "infer_ms_small_sampler_only",
"infer_ms_small_fast", "infer_ms_small_fast_2_threads", "fast_path",
"infer_ms_paper", "action_mse_by_sampling"} plus the conditions.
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


REFERENCE = ("ddpm", 15, "torch")  # today's path: 15 DDPM steps on torch
# The mapped dataset's images are noise (its actions follow the low-dimensional fields), so the
# ActionMSE model leaves vision out and trains several times faster.
MSE_OVERRIDES = ["model.modality=no_vision", "train.eval_every=100000"]
MSE_SAMPLINGS = [("ddpm", 15), ("ddim", 15), ("ddim", 8), ("ddim", 4), ("ddim", 3), ("ddim", 2)]


def runner_for(cfg, data, dims: dict, tmp: Path, backend: str = "torch"):
    from hato_policy.layout import dataset_layout
    from hato_policy.model.policy import DiffusionPolicy
    from hato_policy.runner import PolicyRunner

    from hato_policy import checkpoint

    path = tmp / f"ck-{cfg.preset}"
    if not path.exists():
        checkpoint.save(path, config=cfg, lowdim_dims=dims, ema_model=DiffusionPolicy(cfg, dims),
                        normalizer=data.normalizer, dataset=dataset_layout(cfg, data), step=0)
    return PolicyRunner.from_checkpoint(path, backend=backend)


def infer_ms(paths: dict[str, tuple], obs: dict, runs: int) -> dict[str, float]:
    """Median ms of one chunk per path {name: (runner, sampler, steps)}, timed in turns."""
    for runner, sampler, steps in paths.values():
        runner.set_sampling(sampler, steps)
        runner.warmup()
        runner.predict(obs, seed=0)
    times: dict[str, list[float]] = {name: [] for name in paths}
    for i in range(runs):
        for name, (runner, sampler, steps) in paths.items():
            runner.set_sampling(sampler, steps)
            t0 = time.perf_counter()
            runner.predict(obs, seed=i)
            times[name].append(time.perf_counter() - t0)
    return {name: round(1e3 * statistics.median(t), 1) for name, t in times.items()}


def small_inference(cfg, data, dims: dict, tmp: Path, runs: int) -> dict:
    from hato_policy.serving import DEFAULT_BACKEND

    from hato_policy import fast_inference

    d = cfg.diffusion
    ref = runner_for(cfg, data, dims, tmp)
    fast = runner_for(cfg, data, dims, tmp, DEFAULT_BACKEND)
    one, fast_inference.ONNX_THREADS = fast_inference.ONNX_THREADS, 2
    try:
        fast2 = runner_for(cfg, data, dims, tmp, DEFAULT_BACKEND)
    finally:
        fast_inference.ONNX_THREADS = one
    obs = {f: np.asarray(data.arrays[f][0]) for f in ref.obs_fields}
    fast_sampling = (d.sampler, d.inference_steps)
    ms = infer_ms({"ref": (ref, *REFERENCE[:2]), "sampler_only": (ref, *fast_sampling),
                   "fast": (fast, *fast_sampling), "fast2": (fast2, *fast_sampling)}, obs, runs)
    return {"infer_ms_small": ms["ref"], "infer_ms_small_sampler_only": ms["sampler_only"],
            "infer_ms_small_fast": ms["fast"], "infer_ms_small_fast_2_threads": ms["fast2"],
            "fast_path": f"{d.sampler} {d.inference_steps} steps, {fast.backend}"}


def action_mse_by_sampling(cfg, root: Path, tmp: Path, steps: int) -> dict[str, float]:
    """Held-out ActionMSE of a briefly trained model per sampler / steps (mean of 3 seeds)."""
    from hato_policy.train import action_mse, run_training

    run = run_training(cfg, root, tmp / "mse-run", max_steps=steps, progress=False,
                       log=lambda s: None)
    policy = run.ema.model.eval()
    out = {}
    for sampler, n in MSE_SAMPLINGS:
        policy.set_sampling(sampler, n)
        vals = [action_mse(policy, run.eval_batch, run.device, seed=s) for s in range(3)]
        out[f"{sampler}{n}"] = round(statistics.mean(vals), 4)
    out["mean_chunk_baseline"] = round(float(run.baseline_mse), 4)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps-small", type=int, default=10)
    ap.add_argument("--steps-paper", type=int, default=2)
    ap.add_argument("--loader-batches", type=int, default=20)
    ap.add_argument("--infer-runs", type=int, default=20)
    ap.add_argument("--threads", type=int, help="torch threads (default: free cores)")
    ap.add_argument("--mse-steps", type=int, default=0, help="train cpu-small this many steps "
                    "and report ActionMSE per sampler (0: skip)")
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
    out.update({"loader_samples_per_s_small": None, "infer_ms_small_sampler_only": None,
                "infer_ms_small_fast": None, "infer_ms_small_fast_2_threads": None,
                "fast_path": None, "action_mse_by_sampling": None})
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
            if name == "small":
                out.update(small_inference(cfg, data, dims, tmp, args.infer_runs))
            else:
                ref = runner_for(cfg, data, dims, tmp)
                obs = {f: np.asarray(data.arrays[f][0]) for f in ref.obs_fields}
                out["infer_ms_paper"] = infer_ms({"ref": (ref, *REFERENCE[:2])}, obs,
                                                 max(3, args.infer_runs // 4))["ref"]
            print(json.dumps({name: {k: v for k, v in out.items() if name in k},
                              "load_avg_1min": round(os.getloadavg()[0], 1)}),
                  flush=True)
        if args.mse_steps:
            mse_root = synthetic.write_mapped_dataset(tmp / "mse-ds", episodes=24, steps=30,
                                                      image_size=(64, 80))
            out["action_mse_by_sampling"] = action_mse_by_sampling(
                load_config("cpu-small", overrides=MSE_OVERRIDES), mse_root, tmp, args.mse_steps)
    out.update({"device": "cuda" if torch.cuda.is_available() else "cpu",
                "threads": torch.get_num_threads(), "cores": os.cpu_count(),
                "load_avg_1min": round(os.getloadavg()[0], 1), "batch": 64})
    print(json.dumps(out))


if __name__ == "__main__":
    main()
