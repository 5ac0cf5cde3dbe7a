"""Latency sweep: a checkpoint's success against the delay of its chunks, on the lockstep clock.

The lockstep clock makes the sweep independent of this machine: the sim advances only once the
policy node has answered a tick, and each chunk is used d control steps after the observation
it answers (``hato eval sim --clock lockstep --delay d``), with one observation in flight, as a
server that takes d x 100 ms (at 10 Hz) would. Every aggregation mode runs on the same seeds at
each d; the result is a table, a plot of success against d (as Black et al. 2025 plot their
simulated delays) and, as the last line, one JSON object:
``{"success_by_delay": {"<aggregate>": {"<d>": successes}}, "seeds": N, "default_aggregate": ...}``.

Each delay's evaluation is kept in OUT/d<d>/ (``hato eval sim``'s trials.json, table, plot);
a rerun with the same checkpoint, seeds and modes reuses the delays already measured.

    python bench/latency.py            # the latest `make demo` checkpoint
    python bench/latency.py --checkpoint CK --delays 1 3 5 --aggregate mean inpaint --trials 10
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from hato_policy.ensemble import AUTO, DEFAULT_BLEND_STEPS, MODES, execution_mode

from hato_policy import checkpoint

DELAYS = (1, 2, 3, 5, 8)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog=__doc__.split("\n\n", 1)[1])
    p.add_argument("--checkpoint", type=Path, help="the policy's checkpoint directory (default: "
                   "the latest `make demo` run's, data/demo/<task>/latest/train/checkpoint)")
    p.add_argument("--task", default="slippery_handover", help="sim task")
    p.add_argument("--delays", type=int, nargs="+", default=list(DELAYS),
                   help="control steps from observation to use (default 1 2 3 5 8)")
    p.add_argument("--aggregate", nargs="+", default=list(MODES),
                   help=f"aggregation modes (default all: {' '.join(MODES)})")
    p.add_argument("--trials", type=int, default=20, help="unseen seeds per delay and mode")
    p.add_argument("--seed-start", type=int, help="first seed (default: hato eval sim's)")
    p.add_argument("--blend-steps", type=int, help="the policy node's chunk blending, steps "
                   "(default: the node's)")
    p.add_argument("--compare", nargs="+", type=Path, default=[], metavar="JSON",
                   help="earlier runs' latency.json files, drawn dashed in the plot (before "
                   "and after a change)")
    p.add_argument("--out", type=Path, default=Path("eval/latency"), help="output directory")
    p.add_argument("--default-aggregate", help="the deploy role's default mode for this "
                   "checkpoint, named in the JSON line (default: what auto resolves to)")
    return p.parse_args(argv)


def default_checkpoint(task: str) -> Path:
    """The latest demo run's checkpoint (run folders, or the older single folder)."""
    for path in (Path("data/demo") / task / "latest" / "train" / "checkpoint",
                 Path("data/demo") / task / "run" / "checkpoint"):
        if (path / "config.json").exists():
            return path
    raise SystemExit(f"bench/latency.py: no checkpoint of {task}: pass --checkpoint, or run "
                     f"`make demo TASK={task}` first (it trains one)")


def _plan_key(args: argparse.Namespace, delay: int) -> dict:
    return {"checkpoints": [str(args.checkpoint)], "aggregates": list(args.aggregate),
            "task": args.task, "delay": delay,
            "blend_steps": -1 if args.blend_steps is None else args.blend_steps}


def _cached(args: argparse.Namespace, delay: int, out: Path) -> dict | None:
    """The delay's earlier result, if it was measured with this checkpoint, task and modes."""
    f = out / "trials.json"
    if not f.exists():
        return None
    data = json.loads(f.read_text())
    plan = data.get("plan", {})
    plan.setdefault("blend_steps", -1)  # written before blending existed: the node's default
    same = all(plan.get(k) == v for k, v in _plan_key(args, delay).items())
    enough = len(plan.get("seeds", [])) == args.trials == len(data.get("trials", []))
    start = args.seed_start is None or plan.get("seeds", [None])[0] == args.seed_start
    return data if same and enough and start else None


def run_delay(args: argparse.Namespace, delay: int) -> dict:
    out = args.out / f"d{delay}"
    data = _cached(args, delay, out)
    if data is not None:
        print(f"d={delay}: reusing {out}", file=sys.stderr)
        return data
    cmd = [sys.executable, "-m", "hato.cli.main", "eval", "sim", "--clock", "lockstep",
           "--delay", str(delay), "--checkpoint", str(args.checkpoint), "--task", args.task,
           "--trials", str(args.trials), "--aggregate", *args.aggregate, "--out", str(out),
           "--quiet", *(["--seed-start", str(args.seed_start)] if args.seed_start else []),
           *(["--blend-steps", str(args.blend_steps)] if args.blend_steps is not None else [])]
    t0 = time.monotonic()
    subprocess.run(cmd, check=True)
    print(f"d={delay}: {time.monotonic() - t0:.0f} s", file=sys.stderr)
    return json.loads((out / "trials.json").read_text())


def success_by_delay(results: dict[int, dict]) -> dict[str, dict[str, int]]:
    """{aggregate: {d: successes}} from each delay's trials.json summary."""
    table: dict[str, dict[str, int]] = {}
    for delay, data in sorted(results.items()):
        for row in data["summary"]:
            table.setdefault(row["aggregate"], {})[str(delay)] = int(row["success"])
    return table


def run_label(line: dict) -> str:
    """A run's legend prefix: its horizon and blending, as its JSON line says them."""
    parts = [f"H{line['horizon']}"] if "horizon" in line else []
    if line.get("blend_steps"):
        parts.append(f"blend {line['blend_steps']}")
    return " ".join(parts)


def plot(table: dict[str, dict[str, int]], seeds: int, task: str, path: Path,
         label: str = "", compare: list[dict] | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.6, 3.6))
    runs = [(line["success_by_delay"], line["seeds"], run_label(line), "o--")
            for line in compare or []] + [(table, seeds, label, "o-")]
    for tab, n, name, style in runs:
        for mode, by_d in tab.items():
            ds = sorted(int(d) for d in by_d)
            ax.plot([100 * d for d in ds], [by_d[str(d)] / n for d in ds], style,
                    label=f"{name} {mode}".strip())
    ax.set_xlabel("chunk delay (ms at 10 Hz: d x 100)")
    ax.set_ylabel(f"success ({seeds} seeds)")
    ax.set_ylim(-0.03, 1.03)
    ax.set_title(f"{task}: success against inference delay (lockstep)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def markdown(table: dict[str, dict[str, int]], delays: list[int], seeds: int) -> str:
    head = "| aggregate | " + " | ".join(f"d={d} ({100 * d} ms)" for d in delays) + " |"
    lines = [head, "|---|" + "---|" * len(delays)]
    for mode, by_d in table.items():
        lines.append(f"| {mode} | " + " | ".join(f"{by_d.get(str(d), '-')}/{seeds}"
                                                  for d in delays) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    args.checkpoint = args.checkpoint or default_checkpoint(args.task)
    model = checkpoint.load(args.checkpoint).config.model
    if args.default_aggregate is None:
        args.default_aggregate = execution_mode(AUTO, model.prefix_steps)
    bad = [m for m in args.aggregate if m not in MODES]
    if bad or min(args.delays) < 1 or args.trials < 1:
        raise SystemExit(f"bench/latency.py: modes must be in {MODES} (got {bad}), delays and "
                         "trials at least 1")
    args.out.mkdir(parents=True, exist_ok=True)
    results = {d: run_delay(args, d) for d in sorted(set(args.delays))}
    table = success_by_delay(results)
    (args.out / "latency.md").write_text(markdown(table, sorted(results), args.trials))
    print(markdown(table, sorted(results), args.trials))
    line = {"success_by_delay": table, "seeds": args.trials,
            "default_aggregate": args.default_aggregate, "task": args.task,
            "horizon": model.horizon, "blend_steps": (DEFAULT_BLEND_STEPS if args.blend_steps
                                                       is None else args.blend_steps),
            "seed_list": results[min(results)]["plan"]["seeds"]}
    compare = [json.loads(Path(f).read_text()) for f in args.compare]
    plot(table, args.trials, args.task, args.out / "latency.png", run_label(line), compare)
    (args.out / "latency.json").write_text(json.dumps(line, indent=1))
    print(json.dumps(line))
    return 0


if __name__ == "__main__":
    sys.exit(main())
