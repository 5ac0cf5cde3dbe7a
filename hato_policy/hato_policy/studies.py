"""The paper's analyses as commands: ActionMSE against the number of demonstrations (nested
training subsets) and ActionMSE per modality set (one training run each).

Every run of a study uses the same config, budget, held-out episodes and normalisation (the
dataset's training-split statistics), so the numbers are comparable. Results: ``study.json``,
``study.md`` (a table) and ``study.png`` beside the runs.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from hato.data.dataset import load
from hato_policy.config import MODALITIES, PolicyConfig
from hato_policy.train import train


def _result(run_dir: Path) -> dict[str, Any]:
    meta = json.loads((run_dir / "checkpoint" / "config.json").read_text())
    return {"action_mse": meta["metrics"]["action_mse"],
            "baseline_mean_mse": meta["metrics"]["baseline_mean_mse"],
            "steps": meta["step"], "train_episodes": len(meta["dataset"]["train_episodes"])}


def datasize_study(config: PolicyConfig, dataset: Path | str, out: Path | str, *,
                   sizes: Sequence[int] | None = None, max_steps: int | None = None,
                   max_minutes: float | None = None, progress: bool = True,
                   log: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    data = load(dataset)
    available = sorted(int(k) for k in data.split["subsets"])
    sizes = sorted(sizes) if sizes else available
    bad = [n for n in sizes if not 0 < n <= len(data.split["train_order"])]
    if bad:
        raise ValueError(f"subset sizes {bad} outside 1..{len(data.split['train_order'])} "
                         "training episodes")
    out = Path(out)
    rows = []
    for n in sizes:
        run = out / f"demos{n:04d}"
        train(config, dataset, run, subset=n, max_steps=max_steps, max_minutes=max_minutes,
              progress=progress, log=log)
        rows.append({"demos": n, **_result(run)})
    _write(out, "datasize", rows, "demos", "demonstrations", config)
    return rows


def modality_study(config: PolicyConfig, dataset: Path | str, out: Path | str, *,
                   modalities: Sequence[str] | None = None, max_steps: int | None = None,
                   max_minutes: float | None = None, progress: bool = True,
                   log: Callable[[str], None] | None = None) -> list[dict[str, Any]]:
    data = load(dataset)
    if modalities:
        unknown = [m for m in modalities if m not in MODALITIES]
        if unknown:
            raise ValueError(f"unknown modalities {unknown}; choose from {sorted(MODALITIES)}")
    else:  # every ablation the dataset can feed
        modalities = [m for m in MODALITIES
                      if all(f in data.arrays for f in _with(config, m).model.obs_fields())]
    out = Path(out)
    rows = []
    for m in modalities:
        run = out / m
        train(_with(config, m), dataset, run, max_steps=max_steps, max_minutes=max_minutes,
              progress=progress, log=log)
        rows.append({"modality": m, **_result(run)})
    _write(out, "modality", rows, "modality", "modality set", config)
    return rows


def _with(config: PolicyConfig, modality: str) -> PolicyConfig:
    return replace(config, model=replace(config.model, modality=modality))


def _write(out: Path, kind: str, rows: list[dict[str, Any]], key: str, label: str,
           config: PolicyConfig) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / "study.json").write_text(json.dumps({"study": kind, "preset": config.preset,
                                                "rows": rows}, indent=1))
    lines = [f"| {label} | held-out ActionMSE | predict-the-mean ActionMSE | steps |",
             "|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r[key]} | {r['action_mse']:.4f} | {r['baseline_mean_mse']:.4f} | "
                     f"{r['steps']} |")
    (out / "study.md").write_text("\n".join(lines) + "\n")
    _plot(out / "study.png", kind, rows, key, label)


def _plot(path: Path, kind: str, rows: list[dict[str, Any]], key: str, label: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.8))
    xs = [r[key] for r in rows]
    ys = [r["action_mse"] for r in rows]
    if kind == "datasize":
        ax.plot(xs, ys, "o-", label="policy (EMA)")
        ax.plot(xs, [r["baseline_mean_mse"] for r in rows], "--", color="gray",
                label="predict training mean")
        ax.set(xlabel="number of training demonstrations", ylabel="held-out ActionMSE")
        ax.legend()
    else:
        ax.bar(range(len(xs)), ys)
        ax.set_xticks(range(len(xs)), xs, rotation=30, ha="right")
        ax.set(ylabel="held-out ActionMSE")
    ax.set_title(f"ActionMSE by {label}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
