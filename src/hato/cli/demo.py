"""``hato demo``: the main job in simulation, end to end: demonstrate, learn, deploy, evaluate.

Each stage is a ``hato`` command in a process of its own, its output shown here and kept in
``<out>/logs/<stage>.log``:

1. collect   scripted demonstrations through the record role, one bag per episode, cameras at
             120x160 (a 240x320 camera's field of view at a quarter of its pixels; ``hato
             collect``: sim bridge, Quest reader with the scripted operator, IK arm and hand
             controllers, recorder, each its own process)
2. dataset   the training dataset from the bags (``hato dataset build``)
3. train     the policy with all modalities, within a time budget (``hato train``)
4. evaluate  seeded trials on seeds the policy never saw, through the deploy graph (sim bridge,
             inference server, policy node with the temporal ensemble) on the real-time clock
             (``hato eval sim``)
5. report    ``report.md`` with a contact sheet of one trial, the training curves and the
             success table

The last line printed is one JSON object:
``{"task", "demos", "trials", "successes", "pickups", "train_minutes", "report"}``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class DemoPlan:
    """What the demo does; ``quick`` fits a 2-core laptop, ``full`` is the paper's scale."""

    preset: str
    episodes: int  # seeds the scripted operator demonstrates (successful ones are kept)
    train_minutes: float | None  # training time budget (None: the preset's step count)
    trials: int
    image_size: tuple[int, int]  # the dataset's stored image size (the preset's network input)
    aggregate: str = "mean"
    record_size: tuple[int, int] | None = None  # camera size while recording (None: image_size)

    @property
    def cameras(self) -> tuple[int, int]:
        """The size the sim cameras record at (and the evaluation renders at)."""
        return self.record_size or self.image_size


# Recorded at 120x160: the aspect (and so the field of view) of the sim's 240x320 cameras at a
# quarter of the pixels. The network's own 64x80 has a narrower aspect (1.25, not 1.33), so its
# view is narrower; on an idle 2-core machine the same 60-demonstration run succeeded in 5 of 10
# trials recorded at 64x80 and 9 of 10 at 120x160. Measured there at 120x160: collection about 10
# minutes, 12 minutes of training about 2600 cpu-small steps on two cores, evaluation 3 minutes.
QUICK = DemoPlan("cpu-small", 60, 12.0, 10, (64, 80), record_size=(120, 160))
FULL_EPISODES = {"slippery_handover": 100, "block_stacking": 100, "wine_pouring": 300,
                 "steak_serving": 300}


def plan_for(task: str, full: bool, episodes: int | None, train_minutes: float | None,
             trials: int | None, record_size: tuple[int, int] | None = None) -> DemoPlan:
    if full:
        base = DemoPlan("paper", FULL_EPISODES.get(task, 100), None, 10, (240, 320))
    else:
        base = QUICK
    if record_size is not None and (len(record_size) != 2 or min(record_size) <= 0):
        raise ValueError(f"record size must be two positive numbers H W, got {record_size}")
    return DemoPlan(base.preset, episodes or base.episodes,
                    train_minutes if train_minutes is not None else base.train_minutes,
                    trials or base.trials, base.image_size, base.aggregate,
                    tuple(record_size) if record_size else base.record_size)


class StageFailed(RuntimeError):
    pass


class Stages:
    """Runs the numbered stages, prints one line per stage with its elapsed time."""

    def __init__(self, out: Path, total: int) -> None:
        self.out, self.total, self.n = out, total, 0
        self.t0 = time.monotonic()
        (out / "logs").mkdir(parents=True, exist_ok=True)

    def _clock(self, t: float) -> str:
        m, s = divmod(int(t), 60)
        return f"{m}m{s:02d}s"

    def begin(self, name: str, what: str) -> float:
        self.n += 1
        print(f"\n[{self.n}/{self.total} {name}] {what}  (elapsed {self._clock(time.monotonic() - self.t0)})",
              flush=True)
        return time.monotonic()

    def end(self, name: str, started: float, result: str) -> None:
        print(f"[{self.n}/{self.total} {name}] done in {self._clock(time.monotonic() - started)}: "
              f"{result}", flush=True)

    def run(self, name: str, argv: list[str]) -> str:
        """Run ``hato <argv>``, showing its output (progress bars too); returns what it printed."""
        log_path = self.out / "logs" / f"{name}.log"
        try:
            code, text = self._stream([sys.executable, "-m", "hato.cli.main", *argv], log_path)
        except OSError as exc:  # a full disk, a log folder gone: say which stage it stopped
            raise StageFailed(f"stage {self.n} ({name}) stopped: {exc}") from exc
        if code != 0:
            tail = "\n".join(text.splitlines()[-15:])
            raise StageFailed(f"stage {self.n} ({name}) failed with exit code {code}; its output "
                              f"is in {log_path}. Last lines:\n{tail}")
        return text

    @staticmethod
    def _stream(cmd: list[str], log_path: Path) -> tuple[int, str]:
        """Run ``cmd``, copying its output to the terminal and to ``log_path``."""
        with open(log_path, "wb") as log:
            log.write((" ".join(cmd) + "\n").encode())
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    env=os.environ.copy())
            assert proc.stdout is not None
            try:
                while chunk := proc.stdout.read1(4096):
                    sys.stdout.buffer.write(chunk)
                    sys.stdout.flush()
                    log.write(chunk)
                code = proc.wait()
            finally:
                if proc.poll() is None:  # interrupted: the stage stops its own node processes
                    proc.terminate()
                    proc.wait()
        return code, log_path.read_text(errors="replace")


def last_json(text: str, stage: str) -> dict[str, Any]:
    """The JSON object a stage printed last (its summary)."""
    for line in reversed(text.replace("\r", "\n").splitlines()):
        line = line.strip()
        if line.startswith("{") and line.endswith("}"):
            return json.loads(line)
    raise StageFailed(f"stage {stage} printed no JSON summary")


def _num(x: Any) -> str:
    return "n/a" if x is None else f"{float(x):.4f}"


def write_report(out: Path, task: str, plan: DemoPlan, collected: dict[str, Any],
                 dataset: dict[str, Any], trained: dict[str, Any], evaluated: dict[str, Any],
                 sheet: Path | None) -> Path:
    run_dir = Path(trained["checkpoint"]).parent
    table = (out / "eval" / "table.md").read_text()
    lines = [f"# hato demo: {task}", "",
             f"{collected['successes']} scripted demonstrations of {collected['episodes']} seeds "
             f"({dataset['steps']} steps at 10 Hz), the `{plan.preset}` policy trained for "
             f"{trained['train_minutes']:.1f} min ({trained.get('step', '?')} steps), evaluated "
             f"on {evaluated['trials']} unseen seeds through the deploy graph.", "",
             "## Success", "", table, "", "![success table](eval/results.png)", "",
             "## Training", "",
             f"Held-out ActionMSE {_num(trained.get('action_mse'))} (predicting the training "
             f"mean: {_num(trained.get('baseline_mean_mse'))}).", "",
             f"![loss and ActionMSE]({os.path.relpath(run_dir / 'curves.png', out)})", ""]
    if sheet is not None:
        lines += ["## One trial", "", f"![contact sheet]({os.path.relpath(sheet, out)})", ""]
    lines += ["## Where things are", "",
              f"- bags: `{collected['out']}/bags`", f"- dataset: `{out / 'dataset'}`",
              f"- checkpoint: `{trained['checkpoint']}`", f"- trials: `{out / 'eval'}`",
              f"- logs: `{out / 'logs'}`", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path


def _first_trial_bag(folder: Path) -> Path | None:
    from hato.data import bags as bag_tools

    found = bag_tools.find_bags([folder]) if folder.is_dir() else []
    return found[0] if found else None


def demo(args: argparse.Namespace) -> int:
    task = args.task
    plan = plan_for(task, args.full, args.episodes, args.train_minutes, args.trials,
                    args.record_size)
    out = Path(args.out or f"data/demo/{task}").resolve()
    if not args.keep:
        shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    print(f"hato demo: {task}, {plan.episodes} demonstration seeds, {plan.preset} policy"
          + (f" within {plan.train_minutes:g} min" if plan.train_minutes else "")
          + f", {plan.trials} evaluation trials; everything goes to {out}", flush=True)
    st = Stages(out, 5)
    try:
        return _run(args, task, plan, out, st)
    except StageFailed as exc:
        print(f"\nhato demo: {exc}", file=sys.stderr)
        return 1


def _run(args: argparse.Namespace, task: str, plan: DemoPlan, out: Path, st: Stages) -> int:
    h, w = plan.image_size
    ch, cw = plan.cameras
    t = st.begin("collect", f"{plan.episodes} scripted {task} episodes through the record role, "
                            f"cameras at {ch}x{cw}" + (" (the network's size)" if (ch, cw) == (h, w)
                                                        else f" (the network takes {h}x{w})"))
    # By default recorded at 120x160 (QUICK): a quarter of a 240x320 frame's pixels, the
    # same field of view. The evaluation renders at the recorded size, and the dataset builder
    # and the policy node resize the same way, so training and trials see alike pixels.
    collected = last_json(st.run("collect", [
        "collect", "--task", task, "--episodes", str(plan.episodes), "--out", str(out / "collect"),
        "--keep", "success", "--camera-height", str(ch), "--camera-width", str(cw)]), "collect")
    st.end("collect", t, f"{collected['successes']}/{collected['episodes']} successful, "
                         f"{collected['seconds']:.0f} s")
    if collected["successes"] == 0:
        raise StageFailed("stage 1 (collect) recorded no successful demonstration; see "
                          f"{out / 'collect' / 'logs'}")

    t = st.begin("dataset", "building the training dataset from the bags")
    bags = sorted(str(p) for p in (out / "collect" / "bags").iterdir())
    st.run("dataset", ["dataset", "build", *bags, "--out", str(out / "dataset"), "--size",
                       str(h), str(w), "--overwrite"])
    meta = json.loads((out / "dataset" / "meta.json").read_text())
    dataset = {"episodes": len(meta["episodes"]), "steps": int(meta["num_steps"])}
    st.end("dataset", t, f"{dataset['episodes']} episodes, {dataset['steps']} steps")

    t = st.begin("train", f"the {plan.preset} policy, all modalities")
    train_argv = ["train", "--dataset", str(out / "dataset"), "--preset", plan.preset,
                  "--out", str(out / "run")]
    if plan.train_minutes:
        train_argv += ["--max-minutes", f"{plan.train_minutes:g}"]
    trained = last_json(st.run("train", train_argv), "train")
    trained["train_minutes"] = (time.monotonic() - t) / 60.0
    st.end("train", t, f"{trained.get('step')} steps, held-out ActionMSE "
                       f"{_num(trained.get('action_mse'))} (mean predictor "
                       f"{_num(trained.get('baseline_mean_mse'))})")

    t = st.begin("evaluate", f"{plan.trials} trials on unseen seeds, real-time clock, "
                             f"temporal ensemble '{plan.aggregate}'")
    st.run("evaluate", ["eval", "sim", "--checkpoint", trained["checkpoint"], "--task", task,
                        "--trials", str(plan.trials), "--clock", "real", "--aggregate",
                        plan.aggregate, "--out", str(out / "eval"), "--record",
                        str(out / "eval" / "bags")])
    results = json.loads((out / "eval" / "trials.json").read_text())
    row = results["summary"][0]
    evaluated = {"trials": row["trials"], "successes": row["success"], "pickups": row["pickup"]}
    st.end("evaluate", t, f"success {row['success']}/{row['trials']}, "
                          f"pickup {row['pickup']}/{row['trials']}")

    t = st.begin("report", "contact sheet, curves and success table")
    sheet = None
    bag = _first_trial_bag(out / "eval" / "bags")
    if bag is not None:
        from hato.data import view

        sheet = view.render(bag, out / "trial_sheet.png")
    report = write_report(out, task, plan, collected, dataset, trained, evaluated, sheet)
    st.end("report", t, str(report))

    print("\n" + (out / "eval" / "table.md").read_text())
    print(f"report: {report}")
    print(json.dumps({"task": task, "demos": collected["successes"],
                      "trials": evaluated["trials"], "successes": evaluated["successes"],
                      "pickups": evaluated["pickups"],
                      "train_minutes": round(trained["train_minutes"], 2),
                      "report": str(report)}))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="the main job in simulation: demonstrate, learn, deploy, "
                                    "evaluate, and a report",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="slippery_handover",
                   help="sim task (default slippery_handover; block_stacking works too)")
    p.add_argument("--full", action="store_true",
                   help="the paper preset and demonstration counts (for a GPU machine)")
    p.add_argument("--episodes", type=int, help="demonstration seeds (default 60; --full: the "
                                                "paper's count)")
    p.add_argument("--train-minutes", type=float,
                   help="training time budget in minutes (default 12; --full: none)")
    p.add_argument("--trials", type=int, help="evaluation trials (default 10)")
    p.add_argument("--record-size", type=int, nargs=2, metavar=("H", "W"),
                   help="camera size while recording (default 120 160: a 240x320 camera's "
                        "field of view; --full: 240 320)")
    p.add_argument("--out", help="output folder (default data/demo/<task>)")
    p.add_argument("--keep", action="store_true",
                   help="keep an earlier run's output (collection resumes from its ledger)")
    p.set_defaults(func=demo)
