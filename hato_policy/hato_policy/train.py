"""Training: the loop, held-out ActionMSE, checkpoints, curves; one process or torch DDP.

``train(config, dataset_dir, out_dir)`` runs on the CPU by default and on CUDA where present
(same code). Launched by ``torchrun`` (``hato train --nproc N`` does that), every process trains
on its DistributedSampler shard inside DistributedDataParallel, gloo on the CPU and NCCL on
CUDA; ``train.batch_size`` is the global batch; only rank 0 evaluates, logs and writes.
Run as ``python -m hato_policy.train`` it takes the arguments of ``hato train``.

ActionMSE (the paper's metric) is the mean squared error between the EMA policy's sampled
chunks and the true normalised actions on held-out episodes (padded steps excluded), reported
beside the error of always predicting the training split's mean chunk.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as torch_dist
from torch.utils.data import DataLoader, DistributedSampler

from hato.data.dataset import HatoData, HatoDataset, load
from hato_policy import checkpoint
from hato_policy.config import PolicyConfig
from hato_policy.ema import EMA
from hato_policy.layout import check_fields, dataset_layout, lowdim_dims
from hato_policy.model.policy import DiffusionPolicy


# --- processes ---------------------------------------------------------------------------------
@dataclass
class Dist:
    rank: int = 0
    world: int = 1
    local_rank: int = 0

    @property
    def main(self) -> bool:
        return self.rank == 0

    @property
    def enabled(self) -> bool:
        return self.world > 1


def init_distributed(device: torch.device) -> Dist:
    """Join the torchrun process group when launched by torchrun (WORLD_SIZE > 1)."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return Dist()
    if not torch_dist.is_initialized():
        torch_dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    local = int(os.environ.get("LOCAL_RANK", "0"))
    if device.type == "cpu" and "OMP_NUM_THREADS" not in os.environ:  # share the cores
        local_world = int(os.environ.get("LOCAL_WORLD_SIZE", str(world)))
        torch.set_num_threads(max(1, (os.cpu_count() or 1) // local_world))
    return Dist(torch_dist.get_rank(), torch_dist.get_world_size(), local)


def _cpu_times() -> tuple[float, float] | None:
    """(busy, total) CPU time of the whole machine so far, from Linux's /proc/stat."""
    try:
        with open("/proc/stat") as f:
            fields = [float(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    if len(fields) < 5:
        return None
    idle = fields[3] + fields[4]  # idle + iowait
    total = sum(fields[:8])  # guest time is already counted in user
    return total - idle, total


def busy_cores(sample_s: float = 0.5, times: Callable[[], tuple[float, float] | None] = _cpu_times
               ) -> float:
    """How many cores other work keeps busy now: measured over ``sample_s`` from /proc/stat,
    else the 1-minute load average. The load average lags: right after a collection or a test
    run it still counts their processes, and a training then starts with too few threads."""
    first = times()
    if first is not None:
        time.sleep(sample_s)
        second = times()
        if second is not None and second[1] > first[1]:
            share = (second[0] - first[0]) / (second[1] - first[1])
            return share * (os.cpu_count() or 1)
    try:
        return os.getloadavg()[0]
    except OSError:
        return 0.0


def training_threads(requested: int | None = None, busy: float | None = None) -> int:
    """Intra-op threads for CPU training: ``requested``, else the cores not already busy
    (``busy``: :func:`busy_cores` when not given).

    On a shared machine, more threads than free cores make every step wait for descheduled
    threads (measured here under load: 1.2 s per cpu-small step on one thread, 14-60 s on two).
    """
    if requested:
        return int(requested)
    cores = os.cpu_count() or 1
    busy = busy_cores() if busy is None else busy
    return max(1, min(torch.get_num_threads(), int(cores - busy + 0.5)))


def pick_device(device: str, local_rank: int) -> torch.device:
    if device == "auto":
        device = f"cuda:{local_rank}" if torch.cuda.is_available() else "cpu"
    dev = torch.device(device)
    if dev.type == "cuda":
        torch.cuda.set_device(dev)
    return dev


def to_device(batch: Any, device: torch.device) -> Any:
    if isinstance(batch, torch.Tensor):
        return batch.to(device, non_blocking=True)
    if isinstance(batch, Mapping):
        return {k: to_device(v, device) for k, v in batch.items()}
    return batch


# --- schedule ----------------------------------------------------------------------------------
def lr_factor(step: int, warmup: int, total: int) -> float:
    """Linear warm-up over ``warmup`` steps, then a cosine decay to zero at ``total``."""
    if step < warmup:
        return (step + 1) / warmup
    progress = min(1.0, (step - warmup) / max(1, total - warmup))
    return 0.5 * (1.0 + math.cos(math.pi * progress))


# --- evaluation --------------------------------------------------------------------------------
def _collate(ds: HatoDataset, indices: Sequence[int]) -> dict[str, Any]:
    return torch.utils.data.default_collate([ds[int(i)] for i in indices])


def eval_indices(n: int, count: int) -> np.ndarray:
    """Evenly spaced sample indices (the same every evaluation)."""
    return np.unique(np.linspace(0, n - 1, num=min(n, count)).round().astype(int))


def masked_mse(pred: torch.Tensor, target: torch.Tensor, pad: torch.Tensor) -> float:
    keep = (~pad).float()[..., None]
    return float((((pred - target) ** 2) * keep).sum() / (keep.sum() * pred.shape[-1]))


@torch.no_grad()
def action_mse(policy: DiffusionPolicy, batch: Mapping[str, Any], device: torch.device,
               seed: int = 0, chunk: int = 64) -> float:
    """ActionMSE of sampled chunks against the batch's normalised actions (pads excluded)."""
    gen = torch.Generator(device=device).manual_seed(seed)
    n = batch["action"].shape[0]
    preds = []
    for s in range(0, n, chunk):
        obs = {k: v[s:s + chunk].to(device) for k, v in batch["obs"].items()}
        preds.append(policy.sample(obs, generator=gen).cpu())
    return masked_mse(torch.cat(preds), batch["action"], batch["action_is_pad"])


def mean_chunk(ds: HatoDataset, limit: int = 4096) -> torch.Tensor:
    """The training split's mean normalised chunk (horizon, A): the baseline ActionMSE."""
    idx = eval_indices(len(ds), limit)
    acts = torch.stack([torch.from_numpy(_actions_only(ds, int(i))) for i in idx])
    return acts.mean(0)


def _actions_only(ds: HatoDataset, i: int) -> np.ndarray:
    t = int(ds.rows()[i])
    end = int(ds._end[i])
    idx = np.minimum(np.arange(t, t + ds.horizon), end - 1)
    a = np.asarray(ds.data.arrays["action"][idx], dtype=np.float32)
    return ds.normalizer.normalize("action", a).astype(np.float32)


# --- the run -----------------------------------------------------------------------------------
def make_dataset(config: PolicyConfig, data: HatoData, episodes: Sequence[int]) -> HatoDataset:
    m = config.model
    return HatoDataset(data, horizon=m.horizon, obs_horizon=m.obs_horizon,
                       obs_fields=m.obs_fields(), episodes=list(episodes),
                       image_size=m.image_size)


def config_mismatch(a: PolicyConfig, b: PolicyConfig) -> list[str]:
    """Differences in the model and diffusion groups (training settings may change on resume)."""
    def flat(d: Mapping[str, Any], prefix: str) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(flat(v, f"{prefix}{k}.") if isinstance(v, Mapping) else {prefix + k: v})
        return out

    fa = flat({"model": a.to_dict()["model"], "diffusion": a.to_dict()["diffusion"]}, "")
    fb = flat({"model": b.to_dict()["model"], "diffusion": b.to_dict()["diffusion"]}, "")
    return [f"{k}: {fa.get(k)} vs {fb.get(k)}" for k in sorted(set(fa) | set(fb))
            if fa.get(k) != fb.get(k)]


def stats_mismatch(a: Any, b: Any) -> list[str]:
    diffs = []
    for f in sorted(set(a.stats) | set(b.stats)):
        if f not in a.stats or f not in b.stats:
            diffs.append(f"{f}: present in only one")
            continue
        for k in ("min", "max"):
            if a.stats[f][k].shape != b.stats[f][k].shape or not np.allclose(
                    a.stats[f][k], b.stats[f][k], rtol=1e-6, atol=1e-9):
                diffs.append(f"{f}.{k}")
    return diffs


class Run:
    """State of one training run (kept together so the loop reads as a loop)."""

    def __init__(self, config: PolicyConfig, dataset_dir: Path | str, out_dir: Path | str,
                 subset: int | None, resume: Path | str | None, device: str,
                 log: Callable[[str], None], threads: int | None = None) -> None:
        self.device = pick_device(device, int(os.environ.get("LOCAL_RANK", "0")))
        self.dist = init_distributed(self.device)
        if self.device.type == "cpu" and (threads or not self.dist.enabled):
            torch.set_num_threads(training_threads(threads))
        self.config, self.out, self.log = config, Path(out_dir), log
        self.data = load(dataset_dir)
        check_fields(config, self.data)
        self.train_eps = self.data.episode_ids("train", subset)
        self.test_eps = self.data.episode_ids("test")
        self.normalizer = self.data.normalizer
        self.layout = dataset_layout(config, self.data, self.train_eps)
        self.dims = lowdim_dims(config, self.data)
        torch.manual_seed(config.train.seed)  # identical initial weights on every rank
        self.policy = DiffusionPolicy(config, self.dims).to(self.device)
        self.ema = EMA(self.policy, config.train.ema_power, config.train.ema_max)
        t = config.train
        self.optimizer = torch.optim.AdamW(self.policy.parameters(), lr=t.lr,
                                           betas=tuple(t.betas), weight_decay=t.weight_decay)
        self.step = 0
        self.planned_steps: int | None = None  # the run's step count as asked for
        self.cap_reached = False  # the wall-clock cap stopped it before planned_steps
        self.history: dict[str, list] = {"step": [], "loss": [], "eval_step": [],
                                         "action_mse": [], "samples_per_s": []}
        if resume is not None:
            self._resume(resume)
        self.model: torch.nn.Module = self.policy
        if self.dist.enabled:
            ids = [self.device.index] if self.device.type == "cuda" else None
            self.model = torch.nn.parallel.DistributedDataParallel(self.policy, device_ids=ids)
        torch.manual_seed(t.seed + 1 + 7919 * self.dist.rank + self.step)
        self.train_ds = make_dataset(config, self.data, self.train_eps)
        self.loader, self.sampler = self._loader()
        self.eval_batch = None
        self.baseline_mse: float | None = None
        if self.dist.main and self.test_eps:
            test_ds = make_dataset(config, self.data, self.test_eps)
            self.eval_batch = _collate(test_ds, eval_indices(len(test_ds), t.eval_samples))
            mean = mean_chunk(self.train_ds)
            self.baseline_mse = masked_mse(mean.expand_as(self.eval_batch["action"]),
                                           self.eval_batch["action"],
                                           self.eval_batch["action_is_pad"])

    def _resume(self, path: Path | str) -> None:
        ck = checkpoint.load(path)
        diffs = config_mismatch(ck.config, self.config)
        if diffs:
            raise ValueError(f"cannot resume {ck.path}: its config differs: {'; '.join(diffs)}")
        diffs = checkpoint.dataset_mismatch(ck.dataset, self.layout)
        if diffs:
            raise ValueError(f"cannot resume {ck.path} on this dataset: {'; '.join(diffs)}")
        diffs = stats_mismatch(ck.normalizer, self.normalizer)
        if diffs:
            raise ValueError(f"cannot resume {ck.path}: normalisation statistics differ in "
                             f"{diffs}")
        state = checkpoint.load_train_state(ck.path, self.policy, self.optimizer)
        checkpoint.load_weights(self.ema.model, ck.weights(), f"{ck.path}/model.safetensors")
        self.step = int(state["step"])
        self.ema.step = int(state["ema_step"])
        self.history = state.get("history", self.history)

    def _loader(self) -> tuple[DataLoader, DistributedSampler | None]:
        t = self.config.train
        per_rank = max(1, t.batch_size // self.dist.world)
        sampler = None
        if self.dist.enabled:
            sampler = DistributedSampler(self.train_ds, self.dist.world, self.dist.rank,
                                         shuffle=True, seed=t.seed, drop_last=True)
        workers = t.num_workers
        loader = DataLoader(self.train_ds, batch_size=per_rank, shuffle=sampler is None,
                            sampler=sampler, num_workers=workers,
                            drop_last=len(self.train_ds) // self.dist.world >= per_rank,
                            persistent_workers=workers > 0, pin_memory=self.device.type == "cuda")
        return loader, sampler

    def batches(self) -> Iterator[dict[str, Any]]:
        epoch = 0
        while True:
            if self.sampler is not None:
                self.sampler.set_epoch(epoch)
            yield from self.loader
            epoch += 1

    def evaluate(self) -> float | None:
        if self.eval_batch is None:
            return None
        mse = action_mse(self.ema.model, self.eval_batch, self.device)
        self.history["eval_step"].append(self.step)
        self.history["action_mse"].append(mse)
        return mse

    def save(self) -> Path:
        metrics = {"action_mse": (self.history["action_mse"] or [None])[-1],
                   "baseline_mean_mse": self.baseline_mse, "step": self.step,
                   "planned_steps": self.planned_steps, "cap_reached": self.cap_reached}
        state = {"step": self.step, "ema_step": self.ema.step, "history": self.history}
        path = checkpoint.save(self.out / "checkpoint", config=self.config, lowdim_dims=self.dims,
                               ema_model=self.ema.model, normalizer=self.normalizer,
                               dataset=self.layout, step=self.step, metrics=metrics,
                               model=self.policy, optimizer=self.optimizer, train_state=state)
        (self.out / "history.json").write_text(json.dumps(
            {**self.history, "baseline_mean_mse": self.baseline_mse}, indent=1))
        plot_curves(self.history, self.baseline_mse, self.out / "curves.png")
        return path


def train(config: PolicyConfig, dataset_dir: Path | str, out_dir: Path | str, *,
          max_steps: int | None = None, max_minutes: float | None = None, progress: bool = True,
          resume: Path | str | None = None, subset: int | None = None, device: str = "auto",
          log: Callable[[str], None] | None = None, threads: int | None = None,
          cap_minutes: float | None = None) -> Path:
    """Train and return the checkpoint directory (``out_dir/checkpoint``).

    ``max_steps`` (total, counting resumed steps) and ``max_minutes`` bound the run; the cosine
    schedule spans ``max_steps`` (else ``train.max_steps``), shortened to what the time budget
    allows once the speed is known. ``cap_minutes`` is a hard wall-clock limit that leaves the
    schedule alone (so the result does not depend on the machine's speed until it is hit); a
    run it stops short warns and records ``cap_reached`` and ``planned_steps`` in its metrics.
    """
    return run_training(config, dataset_dir, out_dir, max_steps=max_steps,
                        max_minutes=max_minutes, progress=progress, resume=resume,
                        subset=subset, device=device, log=log, threads=threads,
                        cap_minutes=cap_minutes).out / "checkpoint"


def run_training(config: PolicyConfig, dataset_dir: Path | str, out_dir: Path | str, *,
                 max_steps: int | None = None, max_minutes: float | None = None,
                 progress: bool = True, resume: Path | str | None = None,
                 subset: int | None = None, device: str = "auto",
                 log: Callable[[str], None] | None = None, threads: int | None = None,
                 cap_minutes: float | None = None) -> Run:
    """:func:`train`, returning the finished :class:`Run` (its policy, EMA and history)."""
    t0 = time.monotonic()
    say = log or (lambda s: print(s, file=sys.stderr))
    run = Run(config, dataset_dir, out_dir, subset, resume, device, say, threads)
    tc, dist = config.train, run.dist
    if dist.main:
        run.out.mkdir(parents=True, exist_ok=True)
        import yaml

        (run.out / "config.yaml").write_text(yaml.safe_dump(config.to_dict(), sort_keys=False))
        say(f"training {config.model.modality!r} ({config.preset or 'custom'}) on "
            f"{len(run.train_ds)} samples from {len(run.train_eps)} episodes, "
            f"{len(run.test_eps)} held out; {sum(p.numel() for p in run.policy.parameters()):,} "
            f"parameters; {run.device} ({torch.get_num_threads()} threads), {dist.world} "
            f"process(es); mean-chunk baseline "
            f"ActionMSE {run.baseline_mse if run.baseline_mse is None else round(run.baseline_mse, 4)}")
    total = int(max_steps or tc.max_steps)
    run.planned_steps = total
    bar = None
    if dist.main and progress:
        from tqdm import tqdm

        bar = tqdm(total=total, initial=run.step, unit="step", dynamic_ncols=True)
    global_batch = max(1, tc.batch_size // dist.world) * dist.world
    loss_sum, loss_n, window_t, window_steps = 0.0, 0, time.monotonic(), 0
    eval_cost = 0.0
    budget = TimeBudget(total, None if max_minutes is None else 60.0 * max_minutes, t0,
                        time.monotonic(), run.step,
                        None if cap_minutes is None else 60.0 * cap_minutes)
    run.policy.train()
    batches = run.batches()
    while run.step < total:
        # Rank 0 decides when to stop and how long the schedule is; every rank follows.
        stop, total = _agree(dist, budget, run.step, eval_cost)
        if stop:
            break
        if bar is not None and bar.total != total:
            bar.total = total
            bar.refresh()
        batch = to_device(next(batches), run.device)
        for g in run.optimizer.param_groups:
            g["lr"] = tc.lr * lr_factor(run.step, tc.warmup_steps, total)
        loss = run.model(batch)
        run.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        run.optimizer.step()
        run.ema.update(run.policy)
        run.step += 1
        loss_sum, loss_n, window_steps = loss_sum + loss.item(), loss_n + 1, window_steps + 1
        if not dist.main:
            continue
        if run.step % tc.log_every == 0 or run.step == total:
            rate = window_steps * global_batch / max(1e-9, time.monotonic() - window_t)
            run.history["step"].append(run.step)
            run.history["loss"].append(loss_sum / loss_n)
            run.history["samples_per_s"].append(rate)
            if bar is not None:
                bar.set_postfix(loss=f"{loss_sum / loss_n:.4f}", samples_s=f"{rate:.0f}",
                                mse=_fmt(run.history["action_mse"]))
            loss_sum, loss_n, window_t, window_steps = 0.0, 0, time.monotonic(), 0
        if run.step % tc.eval_every == 0:
            e0 = time.monotonic()
            mse = run.evaluate()
            eval_cost = time.monotonic() - e0
            window_t += eval_cost
            if bar is None and mse is not None:
                say(f"step {run.step}: ActionMSE {mse:.4f}")
            run.policy.train()
        if run.step % tc.checkpoint_every == 0:
            run.save()
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    run.cap_reached = budget.stopped_by == "cap" and run.step < run.planned_steps
    if dist.main and run.cap_reached:
        loop_s = time.monotonic() - budget.loop_t0
        say(cap_warning(run.step, run.planned_steps, cap_minutes or 0.0,
                        (run.step - budget.start_step) / loop_s if loop_s > 0 else 0.0))
    if dist.main:
        if not run.history["eval_step"] or run.history["eval_step"][-1] != run.step:
            run.evaluate()
        path = run.save()
        say(f"done: {run.step} steps in {time.monotonic() - t0:.0f} s; held-out ActionMSE "
            f"{_fmt(run.history['action_mse'])} (mean-chunk baseline "
            f"{run.baseline_mse if run.baseline_mse is None else round(run.baseline_mse, 4)}); "
            f"checkpoint {path}")
    if dist.enabled:
        torch_dist.barrier()
    return run


def _fmt(values: list) -> str:
    return f"{values[-1]:.4f}" if values else "-"


def cap_warning(step: int, planned: int, cap_minutes: float, steps_per_s: float) -> str:
    """The loud line of a run the wall-clock cap stopped short: its result is not the plan's.
    ``steps_per_s`` is this run's pace (resumed steps not counted), so the reader sees why."""
    return (f"WARNING: training stopped by the {cap_minutes:g}-minute cap at step {step} of the "
            f"planned {planned} ({steps_per_s:.2f} steps/s on this machine): the policy is "
            f"undertrained, its results are not those of {planned} steps (a longer cap, "
            f"or a faster or idler machine, reaches them)")


@dataclass
class TimeBudget:
    """Where a time-boxed run's cosine schedule ends, and when it stops.

    The end is estimated afresh at every step from the planned length (the speed measured so
    far, never past ``planned``), not from the last estimate: a slow start (warm-up, a busy
    machine) that pulled it in must not end the run minutes before its budget once the speed
    picks up. ``cap_s`` only stops the run (the schedule keeps its planned end): the result
    stays that of the planned steps unless the cap is hit; ``stopped_by`` says which stopped it.
    """

    planned: int
    budget_s: float | None
    t0: float  # when the run started (its budget counts from here)
    loop_t0: float  # when the training loop started
    start_step: int
    cap_s: float | None = None
    stopped_by: str | None = None  # "cap" or "budget" once one of them stopped the run

    def _left(self, limit_s: float, eval_cost: float, now: float) -> float:
        """Seconds of ``limit_s`` left after room for the final evaluation and save: twice the
        last one, and until one has been measured, 5 % of the limit."""
        return limit_s - (now - self.t0) - max(2.0 * eval_cost, 0.05 * limit_s) - 2.0

    def end(self, step: int, eval_cost: float, now: float) -> tuple[bool, int]:
        if self.cap_s is not None and self._left(self.cap_s, eval_cost, now) <= 0:
            self.stopped_by = "cap"
            return True, self.planned
        if self.budget_s is None:
            return False, self.planned
        left = self._left(self.budget_s, eval_cost, now)
        if left <= 0:
            self.stopped_by = "budget"
            return True, self.planned
        done = step - self.start_step
        if done < 20:
            return False, self.planned
        per_step = (now - self.loop_t0) / done
        return False, max(step + 1, min(self.planned, step + int(left / per_step)))


def _agree(dist: Dist, budget: TimeBudget, step: int, eval_cost: float) -> tuple[bool, int]:
    """Rank 0's :meth:`TimeBudget.end`, broadcast so that every rank follows it."""
    stop, total = (budget.end(step, eval_cost, time.monotonic()) if dist.main
                   else (False, budget.planned))
    if dist.enabled:
        flags = torch.tensor([float(stop), float(total)], dtype=torch.float64)
        torch_dist.broadcast(flags, 0)
        stop, total = bool(flags[0]), int(flags[1])
    return stop, total


def plot_curves(history: Mapping[str, list], baseline: float | None, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.6))
    ax1.plot(history["step"], history["loss"], lw=1)
    ax1.set(xlabel="step", ylabel="training loss (denoising MSE)", yscale="log", title="loss")
    ax2.plot(history["eval_step"], history["action_mse"], "o-", label="policy (EMA)")
    if baseline is not None:
        ax2.axhline(baseline, color="gray", ls="--", label="predict training mean")
    ax2.set(xlabel="step", ylabel="held-out ActionMSE", title="ActionMSE")
    ax2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    """Entry point for ``torchrun ... -m hato_policy.train <hato train arguments>``."""
    import argparse

    from hato_policy import cli

    parser = argparse.ArgumentParser(prog="hato_policy.train", description=cli.TRAIN_HELP)
    cli.add_train_arguments(parser)
    args = parser.parse_args(argv)
    args.nproc = 1  # already launched
    return cli.run_train(args)


if __name__ == "__main__":
    sys.exit(main())
