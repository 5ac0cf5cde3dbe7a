"""``hato demo``: the main job in simulation, end to end: demonstrate, learn, deploy, evaluate.

Each run has a folder of its own, ``<out>/<run-id>/`` (``<out>`` is data/demo/<task> unless
--out says otherwise; the run id is the start time, YYYYMMDD-HHMMSS, so runs sort by age), and
``<out>/latest`` links to the newest one. Earlier runs are never deleted. Each stage is a
``hato`` command in a process of its own, its output shown here and kept in
``<run>/logs/<stage>.log``:

1. collect   scripted demonstrations through the record role, one bag per episode, cameras at
             120x160 (a 240x320 camera's field of view at a quarter of its pixels; ``hato
             collect``: sim bridge, Quest reader with the scripted operator, IK arm and hand
             controllers, recorder, each its own process)
2. dataset   the training dataset from the bags (``hato dataset build``)
3. train     the policy with all modalities for a fixed number of steps (cpu-small: 2000, about
             10-17 minutes on two cores), so its result does not depend on the machine's speed;
             a 20-minute cap stops a machine too slow for them, and the report then says so
             (``hato train --max-steps --cap-minutes``)
4. evaluate  seeded trials on seeds the policy never saw, through the deploy graph (sim bridge,
             inference server, policy node with the temporal ensemble) on the real-time clock,
             where the model's latency costs what it would on the rig (``hato eval sim``)
5. lockstep  the same seeds on the lockstep clock: the sim waits for the policy and uses each
             chunk one control step after its observation, the same on any machine
6. report    ``report.md`` with a contact sheet of one trial, the training curves and the
             success table of both clocks (the real-time clock is the headline); where they
             differ by more than 2 in 10 trials, why, with the chunk round trips measured

Each finished stage leaves a marker in the run folder. ``--resume`` continues the latest run
(``--resume RUN``: that run id or folder) with the plan it started with: finished stages are
skipped and named, and the first unfinished one is cleared of what it left and redone, with
every stage after it.

The last line printed is one JSON object:
``{"task", "demos", "trials", "successes", "pickups", "train_minutes", "report",
"lockstep_successes", "lockstep_pickups", "round_trip_median_s", "train_steps",
"planned_steps", "cap_reached", "run"}`` (successes and pickups: the real-time clock's).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

CONTROL_STEP_S = 0.1  # the policy's 10 Hz control step (hato.rig.CONTROL_RATE_HZ)


@dataclass(frozen=True)
class DemoPlan:
    """What the demo does; ``quick`` fits a 2-core laptop, ``full`` is the paper's scale."""

    preset: str
    episodes: int  # seeds the scripted operator demonstrates (successful ones are kept)
    train_steps: int | None  # optimiser steps (None: the preset's step count)
    cap_minutes: float | None  # wall-clock cap on training (None: no cap)
    trials: int
    image_size: tuple[int, int]  # the dataset's stored image size (the preset's network input)
    aggregate: str = "auto"  # the checkpoint's mode (mean, unless trained with a prefix)
    record_size: tuple[int, int] | None = None  # camera size while recording (None: image_size)

    @property
    def cameras(self) -> tuple[int, int]:
        """The size the sim cameras record at (and the evaluation renders at)."""
        return self.record_size or self.image_size

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> DemoPlan:
        """The plan a run folder recorded (JSON has lists where the plan has tuples)."""
        rec = data.get("record_size")
        return cls(**{**data, "image_size": tuple(data["image_size"]),
                      "record_size": tuple(rec) if rec else None})


# Recorded at 120x160: the aspect (and so the field of view) of the sim's 240x320 cameras at a
# quarter of the pixels. The network's own 64x80 has a narrower aspect (1.25, not 1.33), so its
# view is narrower; on an idle 2-core machine the same 60-demonstration run succeeded in 5 of 10
# trials recorded at 64x80 and 9 of 10 at 120x160. Training: the 9/10 runs trained 2300-2600
# cpu-small steps (3.3-3.8 steps/s on two idle cores), a 5/10 run on a slow day 1344; 2000 steps
# take about 10 minutes on an idle machine and 17 at the 2 steps/s of a busy one, inside the
# 20-minute cap, which only a machine slower than about 1.8 steps/s reaches.
QUICK = DemoPlan("cpu-small", 60, 2000, 20.0, 10, (64, 80), record_size=(120, 160))
FULL_EPISODES = {"slippery_handover": 100, "block_stacking": 100, "wine_pouring": 300,
                 "steak_serving": 300}


def plan_for(task: str, full: bool, episodes: int | None, train_steps: int | None,
             cap_minutes: float | None, trials: int | None,
             record_size: tuple[int, int] | None = None) -> DemoPlan:
    """The quick or full plan, with the options given on the command line."""
    if full:
        base = DemoPlan("paper", FULL_EPISODES.get(task, 100), None, None, 10, (240, 320))
    else:
        base = QUICK
    if record_size is not None and (len(record_size) != 2 or min(record_size) <= 0):
        raise ValueError(f"record size must be two positive numbers H W, got {record_size}")
    if train_steps is not None and train_steps < 1:
        raise ValueError(f"--train-steps must be at least 1, got {train_steps}")
    if cap_minutes is not None and not cap_minutes > 0:
        raise ValueError(f"--cap-minutes must be a positive number of minutes, got {cap_minutes}")
    return DemoPlan(base.preset, episodes or base.episodes,
                    train_steps if train_steps is not None else base.train_steps,
                    cap_minutes if cap_minutes is not None else base.cap_minutes,
                    trials or base.trials, base.image_size, base.aggregate,
                    tuple(record_size) if record_size else base.record_size)


class StageFailed(RuntimeError):
    pass


# --- run folders --------------------------------------------------------------------------------
RUN_FILE = "run.json"
MARKERS = ".stages"  # one <stage>.json per finished stage, its summary inside


def new_run_id(now: float | None = None) -> str:
    """A run id that sorts by start time."""
    return time.strftime("%Y%m%d-%H%M%S", time.localtime(now))


@dataclass
class RunFolder:
    """One demo run's folder: its plan, its stages' outputs and their completion markers."""

    root: Path  # the task's folder of runs (and of the ``latest`` link)
    path: Path
    task: str
    plan: DemoPlan

    @property
    def id(self) -> str:
        return self.path.name

    @classmethod
    def create(cls, root: Path, task: str, plan: DemoPlan) -> RunFolder:
        """A fresh run folder beside the earlier ones (never reusing one), linked as latest."""
        root.mkdir(parents=True, exist_ok=True)
        base, n = new_run_id(), 1
        while True:
            path = root / (base if n == 1 else f"{base}-{n}")
            try:
                path.mkdir()
                break
            except FileExistsError:  # two runs started in the same second
                n += 1
        run = cls(root, path, task, plan)
        _write_json(path / RUN_FILE, {"task": task, "plan": asdict(plan),
                                      "created": time.strftime("%Y-%m-%dT%H:%M:%S")})
        run.link_latest()
        return run

    @classmethod
    def find(cls, root: Path, task: str, which: str = "latest") -> RunFolder:
        """The run to resume: ``latest``, a run id in ``root``, or a run folder's path."""
        if which == "latest":
            path = root / "latest"
            if not (path / RUN_FILE).is_file():
                raise ValueError(f"no earlier {task} run to resume in {root} (hato demo without "
                                 f"--resume starts one)")
        else:
            path = root / which if (root / which).is_dir() else Path(which)
            if not (path / RUN_FILE).is_file():
                known = sorted(p.name for p in root.glob(f"*/{RUN_FILE}"))
                raise ValueError(f"{which} is no demo run (no {RUN_FILE}); the {task} runs in "
                                 f"{root}: {', '.join(known) or 'none'}")
        path = path.resolve()
        data = json.loads((path / RUN_FILE).read_text())
        if data["task"] != task:
            raise ValueError(f"run {path} is a {data['task']} run, not {task} (hato demo --task "
                             f"{data['task']} --resume {path} continues it)")
        return cls(root, path, task, DemoPlan.from_dict(data["plan"]))

    def link_latest(self) -> None:
        """Point ``latest`` at this run atomically: a reader sees the old run or the new one."""
        tmp = self.root / f".latest.{os.getpid()}.tmp"
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        target = self.id if self.path.parent == self.root.resolve() else str(self.path)
        os.symlink(target, tmp)
        os.replace(tmp, self.root / "latest")

    def _marker(self, stage: str) -> Path:
        return self.path / MARKERS / f"{stage}.json"

    def finished(self, stage: str) -> dict[str, Any] | None:
        """The summary a stage left when it finished, or None if it never did."""
        marker = self._marker(stage)
        return json.loads(marker.read_text())["summary"] if marker.is_file() else None

    def mark(self, stage: str, summary: dict[str, Any], seconds: float) -> None:
        """Record that ``stage`` finished (written only after it did, atomically)."""
        self._marker(stage).parent.mkdir(exist_ok=True)
        _write_json(self._marker(stage), {"stage": stage, "seconds": round(seconds, 1),
                                          "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
                                          "summary": summary})

    def clear(self, stage: str, outputs: tuple[str, ...]) -> None:
        """Remove what a stage left (its marker first, so a crash here leaves it unfinished)."""
        self._marker(stage).unlink(missing_ok=True)
        for rel in (*outputs, f"logs/{stage}.log"):
            p = self.path / rel
            if p.is_dir() and not p.is_symlink():
                shutil.rmtree(p)
            elif p.exists() or p.is_symlink():
                p.unlink()


def _write_json(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


# --- stages -------------------------------------------------------------------------------------
class Stages:
    """Runs the numbered stages, prints one line per stage with its elapsed time.

    ``command`` is what a stage's argv is appended to (the ``hato`` CLI unless told otherwise).
    """

    def __init__(self, out: Path, total: int, command: list[str] | None = None) -> None:
        self.out, self.total, self.n = out, total, 0
        self.command = command or [sys.executable, "-m", "hato.cli.main"]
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

    def skip(self, name: str, result: str) -> None:
        self.n += 1
        print(f"[{self.n}/{self.total} {name}] skipped, finished earlier: {result}", flush=True)

    def run(self, name: str, argv: list[str]) -> str:
        """Run ``hato <argv>``, showing its output (progress bars too); returns what it printed."""
        log_path = self.out / "logs" / f"{name}.log"
        try:
            code, text = self._stream([*self.command, *argv], log_path)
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
        log_path.parent.mkdir(parents=True, exist_ok=True)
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


Summaries = dict[str, dict[str, Any]]


@dataclass(frozen=True)
class Stage:
    """One stage: what it does, the paths it writes, and how (from earlier stages' summaries)."""

    name: str
    what: str
    outputs: tuple[str, ...]  # relative to the run folder: cleared before the stage is redone
    action: Callable[[Summaries], dict[str, Any]]  # returns the stage's summary
    result: Callable[[dict[str, Any]], str] = lambda s: "ok"  # the done line's text


def finished_prefix(run: RunFolder, stages: list[Stage]) -> list[str]:
    """The leading stages a resumed run skips: each finished, and so were all before it."""
    done = []
    for stage in stages:
        if run.finished(stage.name) is None:
            break
        done.append(stage.name)
    return done


def run_stages(run: RunFolder, stages: list[Stage], st: Stages, skip: list[str]) -> Summaries:
    """Run the stages in order; those in ``skip`` (a finished prefix) give their recorded
    summary instead. A stage that runs is first cleared of what an earlier try left."""
    results: Summaries = {}
    for stage in stages:
        if stage.name in skip:
            results[stage.name] = run.finished(stage.name) or {}
            st.skip(stage.name, stage.result(results[stage.name]))
            continue
        run.clear(stage.name, stage.outputs)
        started = st.begin(stage.name, stage.what)
        results[stage.name] = stage.action(results)
        run.mark(stage.name, results[stage.name], time.monotonic() - started)
        st.end(stage.name, started, stage.result(results[stage.name]))
    return results


def last_json(text: str, stage: str) -> dict[str, Any]:
    """The JSON object a stage printed last (its summary)."""
    for line in reversed(text.replace("\r", "\n").splitlines()):
        line = line.strip()
        if line.startswith("{") and line.endswith("}"):
            return json.loads(line)
    raise StageFailed(f"stage {stage} printed no JSON summary")


def _num(x: Any) -> str:
    return "n/a" if x is None else f"{float(x):.4f}"


# --- evaluation summaries and the two clocks ------------------------------------------------------
def clock_summary(results: dict[str, Any], table: str) -> dict[str, Any]:
    """One clock's counts, seeds and chunk round trips from its ``trials.json``."""
    row = results["summary"][0]
    plan = results.get("plan", {})
    return {"trials": row["trials"], "successes": row["success"], "pickups": row["pickup"],
            "faults": row.get("faults", 0), "seeds": plan.get("seeds", []),
            "clock": plan.get("clock", "real"), "delay_steps": int(plan.get("delay", 1) or 1),
            "round_trips": round_trip_stats(results.get("trials", [])), "table": table}


def round_trip_stats(trials: list[dict[str, Any]]) -> dict[str, Any]:
    """Median, 90th percentile and longest chunk round trip (s) over every trial, and the share
    longer than one control step. Trials that kept no list give their one latency figure."""
    trips = [float(r) for t in trials for r in (t.get("round_trips_s") or [])]
    if not trips:
        trips = [float(t["latency_s"]) for t in trials
                 if isinstance(t.get("latency_s"), int | float) and t["latency_s"] == t["latency_s"]]
    if not trips:
        return {"chunks": 0, "median_s": None, "p90_s": None, "max_s": None, "late": None}
    trips.sort()
    return {"chunks": len(trips), "median_s": round(statistics.median(trips), 4),
            "p90_s": round(trips[min(len(trips) - 1, int(0.9 * len(trips)))], 4),
            "max_s": round(trips[-1], 4),
            "late": round(sum(r > CONTROL_STEP_S for r in trips) / len(trips), 3)}


def _ms(seconds: float | None) -> str:
    return "n/a" if seconds is None else f"{1000 * seconds:.0f} ms"


def clocks_table(real: dict[str, Any], lock: dict[str, Any]) -> str:
    """The success table of both clocks, the real-time clock first (the headline)."""
    rt = real["round_trips"]
    measured = (f"median {_ms(rt['median_s'])} (90th percentile {_ms(rt['p90_s'])}, longest "
                f"{_ms(rt['max_s'])}) over {rt['chunks']} chunks" if rt["chunks"] else
                "not recorded")
    delay = lock["delay_steps"]
    rows = [("real time (headline)", real, f"measured: {measured}"),
            ("lockstep", lock, f"modelled: each chunk used {delay} control step"
                               f"{'s' if delay != 1 else ''} ({_ms(delay * CONTROL_STEP_S)}) "
                               f"after its observation")]
    lines = ["| clock | pickup | success | faults | chunk round trip |", "|---|---|---|---|---|"]
    for name, c, trip in rows:
        n = c["trials"]
        lines.append(f"| {name} | {c['pickups']}/{n} | {c['successes']}/{n} | {c['faults']} | "
                     f"{trip} |")
    return "\n".join(lines) + "\n"


def clock_gap(real: dict[str, Any], lock: dict[str, Any]) -> str | None:
    """Why the clocks disagree, when they differ by more than 2 successes in 10 trials."""
    n = real["trials"]
    gap = real["successes"] - lock["successes"]
    if abs(gap) * 10 <= 2 * n:
        return None
    rt = real["round_trips"]
    modelled = lock["delay_steps"] * CONTROL_STEP_S
    head = (f"The clocks disagree by more than 2 in 10: {real['successes']}/{n} successes on "
            f"the real-time clock, {lock['successes']}/{n} on the lockstep clock, same seeds.")
    if not rt["chunks"]:
        return (head + " The real-time trials recorded no chunk round trips, so whether the "
                "model's latency explains it cannot be told from this run.")
    trips = (f"chunks came back in a median of {_ms(rt['median_s'])} (90th percentile "
             f"{_ms(rt['p90_s'])}, longest {_ms(rt['max_s'])}; {100 * rt['late']:.0f}% of "
             f"{rt['chunks']} took longer than one {_ms(CONTROL_STEP_S)} control step)")
    slow = rt["p90_s"] > modelled
    if gap < 0 and slow:
        return (head + " On the real-time clock the sim does not wait for the policy, and its " +
                trips + f", against the {_ms(modelled)} the lockstep clock models: the arms "
                f"acted on observations up to {math.ceil(rt['max_s'] / CONTROL_STEP_S - 1e-9)} "
                "control steps "
                "old. The lockstep result is the policy's own; the real-time one is what this "
                "machine's speed (its load) let it reach: an idler or faster machine closes "
                "the gap.")
    if gap > 0 and not slow:
        return (head + " On the real-time clock " + trips + ", mostly sooner than the "
                f"{_ms(modelled)} the lockstep clock models, so the real-time trials acted on "
                "fresher observations.")
    return (head + " The round trips do not explain it: " + trips + f", against the "
            f"{_ms(modelled)} the lockstep clock models. With {n} trials a gap this size can "
            "be chance (the real-time clock's predictions are not seeded by step, the "
            "lockstep clock's are): more trials tell.")


# --- the report ---------------------------------------------------------------------------------
def cap_text(trained: dict[str, Any], cap_minutes: float | None) -> str | None:
    """The report's warning for a training run the wall-clock cap cut short."""
    if not trained.get("cap_reached"):
        return None
    step, planned = trained.get("step"), trained.get("planned_steps")
    rate = step / (60.0 * trained["train_minutes"]) if trained.get("train_minutes") else 0.0
    return (f"**WARNING: training was cut short by the {cap_minutes or 0:g}-minute cap** at "
            f"step {step} of the planned {planned} (about {rate:.1f} steps/s on this machine): "
            f"the policy is undertrained, and the results below are not those of {planned} "
            f"steps. An idler or faster machine, or a longer --cap-minutes, reaches them.")


def write_report(run: RunFolder, results: Summaries, sheet: Path | None) -> Path:
    """``report.md``: what was done, both clocks' success table, training, one trial."""
    out, plan = run.path, run.plan
    collected, dataset, trained = results["collect"], results["dataset"], results["train"]
    real, lock = results["evaluate"], results["lockstep"]
    planned = trained.get("planned_steps")
    steps = (f"{trained.get('step', '?')} steps"
             + (f" of the planned {planned}" if planned and planned != trained.get("step") else ""))
    lines = [f"# hato demo: {run.task}", "", f"Run `{run.id}`.", "",
             f"{collected['successes']} scripted demonstrations of {collected['episodes']} seeds "
             f"({dataset['steps']} steps at 10 Hz), the `{plan.preset}` policy trained for "
             f"{steps} ({trained['train_minutes']:.1f} min), evaluated on {real['trials']} unseen "
             f"seeds through the deploy graph on the real-time clock (the headline: the model's "
             f"latency costs what it would on the rig) and on the lockstep clock (the same on "
             f"any machine).", ""]
    warning = cap_text(trained, plan.cap_minutes)
    lines += [warning, ""] if warning else []
    lines += ["## Success", "", clocks_table(real, lock)]
    gap = clock_gap(real, lock)
    lines += [gap, ""] if gap else []
    lines += ["![success table, real-time clock](eval/results.png)", "",
              "Real-time clock: " + real["table"], "Lockstep clock: " + lock["table"],
              "## Training", "",
              f"Held-out ActionMSE {_num(trained.get('action_mse'))} (predicting the training "
              f"mean: {_num(trained.get('baseline_mean_mse'))}).", "",
              f"![loss and ActionMSE]"
              f"({os.path.relpath(Path(trained['checkpoint']).parent / 'curves.png', out)})", ""]
    if sheet is not None:
        lines += ["## One trial", "", f"![contact sheet]({os.path.relpath(sheet, out)})", ""]
    lines += ["## Where things are", "",
              f"- bags: `{collected['out']}/bags`", f"- dataset: `{out / 'dataset'}`",
              f"- checkpoint: `{trained['checkpoint']}`",
              f"- trials: `{out / 'eval'}` (real time), `{out / 'eval-lockstep'}` (lockstep)",
              f"- logs: `{out / 'logs'}`", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path


def _first_trial_bag(folder: Path) -> Path | None:
    from hato.data import bags as bag_tools

    found = bag_tools.find_bags([folder]) if folder.is_dir() else []
    return found[0] if found else None


# --- the pipeline -------------------------------------------------------------------------------
def _collect(run: RunFolder, st: Stages, results: Summaries) -> dict[str, Any]:
    # By default recorded at 120x160 (QUICK): a quarter of a 240x320 frame's pixels, the
    # same field of view. The evaluation renders at the recorded size, and the dataset builder
    # and the policy node resize the same way, so training and trials see alike pixels.
    ch, cw = run.plan.cameras
    collected = last_json(st.run("collect", [
        "collect", "--task", run.task, "--episodes", str(run.plan.episodes), "--out",
        str(run.path / "collect"), "--keep", "success", "--camera-height", str(ch),
        "--camera-width", str(cw)]), "collect")
    if collected["successes"] == 0:
        raise StageFailed("stage 1 (collect) recorded no successful demonstration; see "
                          f"{run.path / 'collect' / 'logs'}")
    return collected


def _dataset(run: RunFolder, st: Stages, results: Summaries) -> dict[str, Any]:
    h, w = run.plan.image_size
    bags = sorted(str(p) for p in (run.path / "collect" / "bags").iterdir())
    st.run("dataset", ["dataset", "build", *bags, "--out", str(run.path / "dataset"), "--size",
                       str(h), str(w), "--overwrite"])
    meta = json.loads((run.path / "dataset" / "meta.json").read_text())
    return {"episodes": len(meta["episodes"]), "steps": int(meta["num_steps"])}


def _train(run: RunFolder, st: Stages, results: Summaries) -> dict[str, Any]:
    t = time.monotonic()
    argv = ["train", "--dataset", str(run.path / "dataset"), "--preset", run.plan.preset,
            "--out", str(run.path / "train")]
    if run.plan.train_steps:
        argv += ["--max-steps", str(run.plan.train_steps)]
    if run.plan.cap_minutes:
        argv += ["--cap-minutes", f"{run.plan.cap_minutes:g}"]
    trained = last_json(st.run("train", argv), "train")
    trained["train_minutes"] = (time.monotonic() - t) / 60.0
    return trained


def _train_result(trained: dict[str, Any]) -> str:
    cut = (f" (WARNING: the cap stopped it before the planned {trained.get('planned_steps')})"
           if trained.get("cap_reached") else "")
    return (f"{trained.get('step')} steps{cut}, held-out ActionMSE "
            f"{_num(trained.get('action_mse'))} (mean predictor "
            f"{_num(trained.get('baseline_mean_mse'))})")


def _evaluate(clock: str, run: RunFolder, st: Stages, results: Summaries) -> dict[str, Any]:
    """One clock's trials; the lockstep clock replays the real-time clock's seeds."""
    name, folder = ("evaluate", "eval") if clock == "real" else ("lockstep", "eval-lockstep")
    argv = ["eval", "sim", "--checkpoint", results["train"]["checkpoint"], "--task", run.task,
            "--trials", str(run.plan.trials), "--clock", clock, "--aggregate",
            run.plan.aggregate, "--out", str(run.path / folder)]
    if clock == "real":
        argv += ["--record", str(run.path / folder / "bags")]
    else:
        argv += ["--seeds", *(str(s) for s in results["evaluate"]["seeds"])]
    st.run(name, argv)
    data = json.loads((run.path / folder / "trials.json").read_text())
    return clock_summary(data, (run.path / folder / "table.md").read_text())


def _eval_result(c: dict[str, Any]) -> str:
    return f"success {c['successes']}/{c['trials']}, pickup {c['pickups']}/{c['trials']}"


def _report(run: RunFolder, st: Stages, results: Summaries) -> dict[str, Any]:
    sheet = None
    bag = _first_trial_bag(run.path / "eval" / "bags")
    if bag is not None:
        from hato.data import view

        sheet = view.render(bag, run.path / "trial_sheet.png")
    return {"report": str(write_report(run, results, sheet))}


def pipeline(run: RunFolder, st: Stages) -> list[Stage]:
    """The demo's six stages, in order."""
    p, task = run.plan, run.task
    ch, cw = p.cameras
    h, w = p.image_size
    size = " (the network's size)" if (ch, cw) == (h, w) else f" (the network takes {h}x{w})"
    steps = f"{p.train_steps} steps" if p.train_steps else "the preset's steps"
    cap = f", capped at {p.cap_minutes:g} min" if p.cap_minutes else ""

    def bind(fn: Callable[..., dict[str, Any]], *pre: Any) -> Callable[[Summaries], dict]:
        return lambda results: fn(*pre, run, st, results)

    return [
        Stage("collect", f"{p.episodes} scripted {task} episodes through the record role, "
                         f"cameras at {ch}x{cw}{size}", ("collect",), bind(_collect),
              lambda c: f"{c['successes']}/{c['episodes']} successful, {c['seconds']:.0f} s"),
        Stage("dataset", "building the training dataset from the bags", ("dataset",),
              bind(_dataset), lambda d: f"{d['episodes']} episodes, {d['steps']} steps"),
        Stage("train", f"the {p.preset} policy, all modalities, {steps}{cap}", ("train",),
              bind(_train), _train_result),
        Stage("evaluate", f"{p.trials} trials on unseen seeds, real-time clock, temporal "
                          f"ensemble '{p.aggregate}'", ("eval",), bind(_evaluate, "real"),
              _eval_result),
        Stage("lockstep", "the same seeds on the lockstep clock", ("eval-lockstep",),
              bind(_evaluate, "lockstep"), _eval_result),
        Stage("report", "contact sheet, curves and the success table of both clocks",
              ("report.md", "trial_sheet.png"), bind(_report), lambda r: r["report"]),
    ]


# --- the command --------------------------------------------------------------------------------
PLAN_OPTIONS = ("full", "episodes", "train_steps", "cap_minutes", "trials", "record_size")


def open_run(args: argparse.Namespace, root: Path) -> RunFolder:
    """A fresh run folder, or with --resume the run to continue (with the plan it began with)."""
    if args.resume is None:
        plan = plan_for(args.task, args.full, args.episodes, args.train_steps, args.cap_minutes,
                        args.trials, args.record_size)
        return RunFolder.create(root, args.task, plan)
    given = [f"--{o.replace('_', '-')}" for o in PLAN_OPTIONS if getattr(args, o, None)]
    if given:
        raise ValueError(f"--resume continues a run with the plan it started with; leave out "
                         f"{', '.join(given)} (or start a new run without --resume)")
    run = RunFolder.find(root, args.task, args.resume)
    run.link_latest()
    return run


def final_line(run: RunFolder, results: Summaries) -> dict[str, Any]:
    """The last line's JSON: the real-time clock's counts first, as before, then the rest."""
    trained, real, lock = results["train"], results["evaluate"], results["lockstep"]
    return {"task": run.task, "demos": results["collect"]["successes"],
            "trials": real["trials"], "successes": real["successes"], "pickups": real["pickups"],
            "train_minutes": round(trained["train_minutes"], 2),
            "report": results["report"]["report"], "lockstep_successes": lock["successes"],
            "lockstep_pickups": lock["pickups"],
            "round_trip_median_s": real["round_trips"]["median_s"],
            "train_steps": trained.get("step"), "planned_steps": trained.get("planned_steps"),
            "cap_reached": bool(trained.get("cap_reached")), "run": str(run.path)}


def demo(args: argparse.Namespace) -> int:
    root = Path(args.out or f"data/demo/{args.task}").resolve()
    run = open_run(args, root)
    p = run.plan
    st = Stages(run.path, 6)
    stages = pipeline(run, st)
    skip = finished_prefix(run, stages) if args.resume is not None else []
    print(f"hato demo: {run.task}, {p.episodes} demonstration seeds, {p.preset} policy"
          + (f" {p.train_steps} steps" if p.train_steps else "")
          + (f" (capped at {p.cap_minutes:g} min)" if p.cap_minutes else "")
          + f", {p.trials} evaluation trials on the real-time and lockstep clocks; run "
          f"{run.id} in {run.path} ({root / 'latest'} links to it)", flush=True)
    if args.resume is not None:
        print(f"resuming run {run.id}: skipping {', '.join(skip) or 'nothing'} (finished); "
              f"running {', '.join(s.name for s in stages if s.name not in skip) or 'nothing'}",
              flush=True)
    try:
        results = run_stages(run, stages, st, skip)
    except StageFailed as exc:
        print(f"\nhato demo: {exc}\n(hato demo --resume {run.id} redoes it and what follows)",
              file=sys.stderr)
        return 1
    real, lock = results["evaluate"], results["lockstep"]
    print("\n" + clocks_table(real, lock))
    for text in (cap_text(results["train"], p.cap_minutes), clock_gap(real, lock)):
        if text:
            print(text + "\n")
    print(f"report: {results['report']['report']}")
    print(json.dumps(final_line(run, results)))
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
    p.add_argument("--train-steps", type=int, metavar="N",
                   help=f"training steps (default {QUICK.train_steps}; --full: the preset's)")
    p.add_argument("--cap-minutes", type=float, metavar="M",
                   help=f"wall-clock cap on training: a machine too slow for the steps stops "
                        f"after M minutes and the report warns (default {QUICK.cap_minutes:g}; "
                        f"--full: none)")
    p.add_argument("--trials", type=int, help="evaluation trials per clock (default 10)")
    p.add_argument("--record-size", type=int, nargs=2, metavar=("H", "W"),
                   help="camera size while recording (default 120 160: a 240x320 camera's "
                        "field of view; --full: 240 320)")
    p.add_argument("--out", help="the folder of this task's runs (default data/demo/<task>); "
                                 "each run goes to OUT/<run-id>, OUT/latest links to the newest")
    p.add_argument("--resume", nargs="?", const="latest", metavar="RUN",
                   help="continue the latest run (or RUN: a run id or folder), skipping its "
                        "finished stages and redoing the first unfinished one")
    p.set_defaults(func=demo)
