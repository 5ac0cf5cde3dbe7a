"""``hato train``, ``hato eval mse`` and ``hato study``: the policy's commands.

``EVAL_COMMANDS`` lists the ``hato eval`` subcommands as (name, register_fn) pairs; each
register_fn adds its parser to the ``eval`` subparsers.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from hato_policy.evaluate import register_eval_sim

TRAIN_HELP = """\
Train the visuotactile diffusion policy on a dataset built by `hato dataset build`.

Shows a progress bar (loss, samples/s, ETA), evaluates held-out ActionMSE every
train.eval_every steps, and writes OUT/checkpoint (safetensors + config.json + stats.json),
OUT/history.json, OUT/curves.png and OUT/config.yaml. CPU by default here, CUDA where present.
Length: --max-steps N trains N steps whatever the machine's speed (--cap-minutes M adds a
wall-clock cap that warns when it cuts them short); --max-minutes M fits the schedule to M
minutes instead, so a slower machine trains fewer steps.
--nproc N trains with N DistributedDataParallel processes through torchrun (gloo on CPU,
NCCL on CUDA); for several machines run torchrun yourself:
  torchrun --nnodes 2 --nproc_per_node 8 --rdzv_backend c10d --rdzv_endpoint HOST:29400 \\
      -m hato_policy.train --dataset DIR ...
Presets: cpu-small (minutes on a laptop CPU) and paper (the paper's scale)."""


def add_config_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default=None,
                   help="config preset: cpu-small (default) or paper")
    p.add_argument("--config", type=Path, help="a YAML config file (instead of a preset)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field, e.g. --set model.unet.dims=[64,128,256] "
                        "--set model.modality=no_touch (repeatable)")


def add_train_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dataset", type=Path, required=True, help="dataset directory")
    add_config_arguments(p)
    p.add_argument("--out", type=Path, help="run directory (default runs/<dataset>-<modality>-"
                   "<time>; with --resume, the resumed run's directory)")
    p.add_argument("--max-minutes", type=float, help="stop cleanly within this time budget "
                   "(the cosine schedule is fitted to it)")
    p.add_argument("--max-steps", type=int, help="total optimiser steps (default "
                   "train.max_steps)")
    p.add_argument("--cap-minutes", type=float, metavar="M",
                   help="a wall-clock cap: train the planned steps (--max-steps), but stop "
                   "cleanly after M minutes if they are not done by then. Unlike --max-minutes "
                   "the cosine schedule keeps its planned end, so the result does not depend "
                   "on the machine's speed; a run the cap cut short prints a WARNING and "
                   "records cap_reached, step and planned_steps in its summary")
    p.add_argument("--resume", type=Path, help="continue a run from its checkpoint (run "
                   "directory or checkpoint directory); model and dataset must match")
    p.add_argument("--subset", type=int, help="train on the nested subset of this many "
                   "training episodes")
    p.add_argument("--device", default="auto", help="auto (cuda if present), cpu, cuda, cuda:1")
    p.add_argument("--threads", type=int, help="CPU threads per process (default: the cores "
                   "not already busy, measured over half a second)")
    p.add_argument("--nproc", type=int, default=1, help="DDP processes on this machine "
                   "(launched through torchrun)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def config_from_args(args: argparse.Namespace):
    from hato_policy.config import load_config

    if getattr(args, "resume", None) is not None and args.preset is None and args.config is None:
        from hato_policy import checkpoint
        from hato_policy.config import PolicyConfig, apply_overrides

        data = checkpoint.load(args.resume).config.to_dict()
        return PolicyConfig.from_dict(apply_overrides(data, args.overrides))
    return load_config(args.preset or "cpu-small", args.config, args.overrides)


def default_out(dataset: Path, modality: str) -> Path:
    return Path("runs") / f"{Path(dataset).resolve().name}-{modality}-{time.strftime('%Y%m%d-%H%M%S')}"


def run_train(args: argparse.Namespace) -> int:
    cap = getattr(args, "cap_minutes", None)
    if cap is not None and not cap > 0:
        raise ValueError(f"--cap-minutes must be a positive number of minutes, got {cap:g}")
    if args.nproc > 1 and "WORLD_SIZE" not in os.environ:
        return _launch_torchrun(args)
    from hato_policy.train import train

    config = config_from_args(args)
    out = args.out
    if out is None and args.resume is not None:
        from hato_policy import checkpoint

        ck = checkpoint.resolve(args.resume)
        out = ck.parent if ck.name == "checkpoint" else ck
    if out is None:  # every rank must agree: only torchrun-free runs pick a fresh name
        out = default_out(args.dataset, config.model.modality)
    path = train(config, args.dataset, out, max_steps=args.max_steps,
                 max_minutes=args.max_minutes, progress=not args.no_progress,
                 resume=args.resume, subset=args.subset, device=args.device,
                 threads=args.threads, cap_minutes=cap)
    if int(os.environ.get("RANK", "0")) == 0:
        meta = json.loads((path / "config.json").read_text())
        print(json.dumps({"checkpoint": str(path), **meta["metrics"]}))
    return 0


def _launch_torchrun(args: argparse.Namespace) -> int:
    """Re-run this command under torchrun with N local processes (torch's launcher, not ours)."""
    if args.out is None:
        preset_cfg = config_from_args(args)
        args.out = default_out(args.dataset, preset_cfg.model.modality)
    argv = [a for a in sys.argv[1:]]
    # Drop the launcher options; pass the rest through, with the run directory fixed.
    cleaned, skip = [], False
    for a in argv[argv.index("train") + 1:] if "train" in argv else argv:
        if skip:
            skip = False
            continue
        if a == "--nproc":
            skip = True
            continue
        if a.startswith("--nproc="):
            continue
        cleaned.append(a)
    if "--out" not in cleaned and not any(a.startswith("--out=") for a in cleaned):
        cleaned += ["--out", str(args.out)]
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone",
           f"--nproc_per_node={args.nproc}", "-m", "hato_policy.train", *cleaned]
    return subprocess.call(cmd)


def register_train(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the visuotactile diffusion policy",
                       description=TRAIN_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_train_arguments(p)
    p.set_defaults(func=run_train)


def register_eval_mse(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("mse", help="held-out ActionMSE of a checkpoint on a dataset split",
                       description="ActionMSE (the paper's metric): MSE between the EMA "
                       "policy's sampled chunks and the true normalised actions, padded steps "
                       "excluded, beside the error of predicting the checkpoint's training mean.")
    p.add_argument("--checkpoint", type=Path, required=True, help="checkpoint or run directory")
    p.add_argument("--dataset", type=Path, required=True, help="dataset directory")
    p.add_argument("--split", default="test", choices=("train", "test", "all"))
    p.add_argument("--samples", type=int, default=512, help="at most this many samples "
                   "(evenly spaced)")
    p.add_argument("--device", default="auto")
    p.set_defaults(func=run_eval_mse)


def run_eval_mse(args: argparse.Namespace) -> int:
    from hato_policy.evaluation import evaluate_mse

    result = evaluate_mse(args.checkpoint, args.dataset, args.split, args.samples, args.device)
    print(json.dumps(result))
    return 0


def register_study(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("study", help="the paper's ActionMSE studies: data size, modality",
                       description="Train once per nested training subset (datasize) or per "
                       "modality set (modality) with the same config and budget, then write "
                       "OUT/study.md (table), OUT/study.json and OUT/study.png (plot).")
    kinds = p.add_subparsers(dest="study", metavar="<study>", required=True)
    for name, text in (("datasize", "ActionMSE against the number of demonstrations"),
                       ("modality", "ActionMSE per modality set (the paper's ablations)")):
        q = kinds.add_parser(name, help=text, description=text)
        q.add_argument("--dataset", type=Path, required=True, help="dataset directory")
        add_config_arguments(q)
        q.add_argument("--out", type=Path, help=f"study directory (default runs/study-{name}-"
                       "<time>)")
        q.add_argument("--max-minutes", type=float, help="time budget of each training run")
        q.add_argument("--max-steps", type=int, help="steps of each training run")
        if name == "datasize":
            q.add_argument("--sizes", help="comma-separated subset sizes (default: the "
                           "dataset's nested subsets)")
        else:
            q.add_argument("--modalities", help="comma-separated modality sets (default: every "
                           "one the dataset can feed)")
        q.add_argument("--no-progress", action="store_true")
        q.set_defaults(func=run_study)


def run_study(args: argparse.Namespace) -> int:
    from hato_policy import studies

    config = config_from_args(args)
    out = args.out or Path("runs") / f"study-{args.study}-{time.strftime('%Y%m%d-%H%M%S')}"
    common = {"max_steps": args.max_steps, "max_minutes": args.max_minutes,
              "progress": not args.no_progress}
    if args.max_steps is None and args.max_minutes is None:
        raise ValueError("give each run a budget: --max-minutes or --max-steps")
    if args.study == "datasize":
        sizes = [int(x) for x in args.sizes.split(",")] if args.sizes else None
        rows = studies.datasize_study(config, args.dataset, out, sizes=sizes, **common)
    else:
        mods = args.modalities.split(",") if args.modalities else None
        rows = studies.modality_study(config, args.dataset, out, modalities=mods, **common)
    print((out / "study.md").read_text(), end="")
    print(json.dumps({"study": args.study, "out": str(out), "rows": rows}))
    return 0


EVAL_COMMANDS: list[tuple[str, Callable[[argparse._SubParsersAction], None]]] = [
    ("mse", register_eval_mse),
    ("sim", register_eval_sim),
]


def register(sub: argparse._SubParsersAction) -> None:
    register_train(sub)
    register_study(sub)
    ev = sub.add_parser("eval", help="evaluate a policy checkpoint",
                        description="Evaluate a trained policy: " +
                        ", ".join(n for n, _ in EVAL_COMMANDS) + ".")
    ev_sub = ev.add_subparsers(dest="eval_command", metavar="<what>", required=True)
    for _, register_fn in EVAL_COMMANDS:
        register_fn(ev_sub)
