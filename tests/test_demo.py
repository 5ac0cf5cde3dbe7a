"""`hato demo`'s orchestration: plans, stage summaries, and a failing stage that names itself."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import pytest

from hato.cli import demo
from hato.cli.main import main


def test_quick_plan_fits_a_laptop_and_full_plan_is_the_papers():
    quick = demo.plan_for("slippery_handover", False, None, None, None, None)
    assert quick.preset == "cpu-small" and quick.trials == 10
    # a step count, whatever the machine's speed, with a wall-clock cap as the guard
    assert 1400 <= quick.train_steps <= 2400 and quick.cap_minutes == 20.0
    full = demo.plan_for("wine_pouring", True, None, None, None, None)
    assert full.preset == "paper" and full.episodes == 300
    assert full.train_steps is None and full.cap_minutes is None
    assert full.image_size == (240, 320)
    custom = demo.plan_for("block_stacking", False, 7, 300, 2.5, 3)
    assert (custom.episodes, custom.train_steps, custom.cap_minutes, custom.trials) == (
        7, 300, 2.5, 3)
    # recorded with a 240x320 camera's field of view, stored at the network's size
    assert quick.cameras == (120, 160) and quick.image_size == (64, 80)
    assert full.cameras == (240, 320)
    small = demo.plan_for("slippery_handover", False, None, None, None, None, (64, 80))
    assert small.cameras == small.image_size == (64, 80)
    with pytest.raises(ValueError, match="record size"):
        demo.plan_for("slippery_handover", False, None, None, None, None, (0, 160))
    with pytest.raises(ValueError, match="--train-steps"):
        demo.plan_for("slippery_handover", False, None, 0, None, None)
    with pytest.raises(ValueError, match="--cap-minutes"):
        demo.plan_for("slippery_handover", False, None, None, -1.0, None)
    # a run folder keeps its plan as JSON and gets the same plan back
    assert demo.DemoPlan.from_dict(json.loads(json.dumps(asdict(quick)))) == quick


def test_last_json_takes_the_summary_line_after_progress_output():
    text = 'progress 10%\rprogress 100%\n{"a": 1}\nnoise\n{"checkpoint": "x", "step": 5}\n'
    assert demo.last_json(text, "train") == {"checkpoint": "x", "step": 5}
    with pytest.raises(demo.StageFailed, match="train printed no JSON"):
        demo.last_json("no summary here\n", "train")


def test_a_failing_stage_names_itself_its_log_and_its_last_lines(tmp_path, monkeypatch, capsys):
    stages = demo.Stages(tmp_path, 5)
    stages.begin("collect", "first")
    # a command that exists and fails: `hato bag info` of a folder that is no bag
    with pytest.raises(demo.StageFailed) as err:
        stages.run("collect", ["bag", "info", str(tmp_path / "nothing")])
    msg = str(err.value)
    assert "stage 1 (collect) failed with exit code" in msg
    assert str(tmp_path / "logs" / "collect.log") in msg
    log = (tmp_path / "logs" / "collect.log").read_text()
    assert sys.executable in log.splitlines()[0]
    assert "nothing" in log


def test_a_stage_shows_and_keeps_its_output(tmp_path, capsys):
    stages = demo.Stages(tmp_path, 1)
    stages.begin("help", "the CLI's help")
    text = stages.run("help", ["--help"])
    assert "hato" in text and "demo" in text
    assert "demo" in capsys.readouterr().out


def test_a_stage_whose_log_cannot_be_written_names_itself_and_the_error(tmp_path):
    stages = demo.Stages(tmp_path, 5)
    (tmp_path / "logs").rmdir()  # the log folder gone while the demo runs
    (tmp_path / "logs").write_text("a file where the log folder was")
    stages.begin("dataset", "first")
    stages.begin("train", "second")
    with pytest.raises(demo.StageFailed, match=r"stage 2 \(train\) stopped: .*logs"):
        stages.run("train", ["--help"])


# --- run folders and resuming ---------------------------------------------------------------------
def test_each_run_gets_its_own_folder_and_latest_links_the_newest(tmp_path):
    assert demo.new_run_id(0.0) < demo.new_run_id(86400.0 * 400)  # ids sort by start time
    plan = demo.plan_for("slippery_handover", False, 3, None, None, None)
    first = demo.RunFolder.create(tmp_path, "slippery_handover", plan)
    (first.path / "report.md").write_text("the first run's report")
    second = demo.RunFolder.create(tmp_path, "slippery_handover", plan)
    assert first.path != second.path and sorted([first.id, second.id]) == [first.id, second.id]
    assert (first.path / "report.md").read_text() == "the first run's report"  # never deleted
    latest = tmp_path / "latest"
    assert latest.is_symlink() and os.readlink(latest) == second.id  # relative: folder can move
    assert latest.resolve() == second.path.resolve()
    assert not list(tmp_path.glob(".latest*"))  # the temporary link was renamed into place
    found = demo.RunFolder.find(tmp_path, "slippery_handover")
    assert found.path == second.path.resolve() and found.plan == plan
    assert demo.RunFolder.find(tmp_path, "slippery_handover", first.id).path == first.path


def test_resume_errors_are_clear(tmp_path, capsys):
    with pytest.raises(ValueError, match="no earlier slippery_handover run to resume"):
        demo.RunFolder.find(tmp_path, "slippery_handover")
    plan = demo.plan_for("block_stacking", False, 3, None, None, None)
    other = demo.RunFolder.create(tmp_path / "elsewhere", "block_stacking", plan)
    with pytest.raises(ValueError, match="is a block_stacking run, not slippery_handover"):
        demo.RunFolder.find(tmp_path, "slippery_handover", str(other.path))
    with pytest.raises(ValueError, match=f"nosuch is no demo run.*runs in {tmp_path}: none"):
        demo.RunFolder.find(tmp_path, "slippery_handover", "nosuch")
    # through the command line: exit code 2 and the reason, nothing run
    assert main(["demo", "--out", str(tmp_path), "--resume"]) == 2
    assert "no earlier slippery_handover run" in capsys.readouterr().err
    demo.RunFolder.create(tmp_path, "slippery_handover", plan)
    assert main(["demo", "--out", str(tmp_path), "--resume", "--episodes", "9"]) == 2
    assert "leave out --episodes" in capsys.readouterr().err


# A stand-in stage command: makes its folder (failing if an earlier try's is still there, as a
# stage that was not cleared would trip over it), leaves a file, prints a summary, and fails
# when told to, after leaving its half-done output.
STAND_IN = """
import json, pathlib, sys
out = pathlib.Path(sys.argv[1])
out.mkdir()
(out / "made").write_text("x")
print(json.dumps({"out": str(out), "try": sys.argv[3]}))
sys.exit(3 if sys.argv[2] == "fail" else 0)
"""


def _stand_in_stages(run, st, calls: list[str], fail: set[str], attempt: str):
    def action(name: str):
        def act(results):
            calls.append(name)
            text = st.run(name, [str(run.path / name), "fail" if name in fail else "ok", attempt])
            return {**demo.last_json(text, name), "before": sorted(results)}
        return act
    return [demo.Stage(n, f"stand-in {n}", (n,), action(n), lambda s: s["out"])
            for n in ("one", "two", "three")]


def test_resume_skips_finished_stages_and_redoes_an_unfinished_one(tmp_path, capsys):
    plan = demo.plan_for("slippery_handover", False, 3, None, None, None)
    run = demo.RunFolder.create(tmp_path, "slippery_handover", plan)
    cmd = [sys.executable, "-c", STAND_IN]
    calls: list[str] = []
    st = demo.Stages(run.path, 3, cmd)
    stages = _stand_in_stages(run, st, calls, {"two"}, "first")
    with pytest.raises(demo.StageFailed, match=r"stage 2 \(two\) failed"):
        demo.run_stages(run, stages, st, [])
    assert calls == ["one", "two"] and (run.path / "two" / "made").exists()  # half done
    assert run.finished("one") is not None and run.finished("two") is None
    run.mark("three", {"out": "stale"}, 1.0)  # a marker after an unfinished stage is not kept

    calls.clear()
    again = demo.RunFolder.find(tmp_path, "slippery_handover")
    st = demo.Stages(again.path, 3, cmd)
    stages = _stand_in_stages(again, st, calls, set(), "second")
    skip = demo.finished_prefix(again, stages)
    assert skip == ["one"]
    capsys.readouterr()
    results = demo.run_stages(again, stages, st, skip)
    assert calls == ["two", "three"]  # one was skipped; two redone from a cleared folder
    out = capsys.readouterr().out
    assert "[1/3 one] skipped, finished earlier" in out and "[2/3 two] done in" in out
    assert results["one"]["try"] == "first" and results["two"]["try"] == "second"
    assert results["three"]["before"] == ["one", "two"] and results["three"]["try"] == "second"
    assert all(again.finished(n) for n in ("one", "two", "three"))
    log = (again.path / "logs" / "two.log").read_text()
    assert "second" in log and "first" not in log  # the failed try's log was cleared too


def _trials(successes: int, n: int = 10, trips: list[float] | None = None,
            clock: str = "real") -> dict:
    """A ``trials.json`` as ``hato eval sim`` writes it."""
    seeds = list(range(10000, 10000 + n))
    return {"plan": {"seeds": seeds, "clock": clock, "delay": 1},
            "summary": [{"checkpoint": "c", "aggregate": "mean", "trials": n,
                         "pickup": min(n, successes + 1), "success": successes, "faults": 0}],
            "trials": [{"seed": s, "round_trips_s": trips or [], "latency_s": float("nan")}
                       for s in seeds]}


def _results(real: dict, lock: dict, cap: bool = False) -> dict:
    trained = {"checkpoint": "/x/train/checkpoint", "step": 1500 if cap else 2000,
               "planned_steps": 2000, "cap_reached": cap, "train_minutes": 19.0,
               "action_mse": 0.01, "baseline_mean_mse": 0.3}
    return {"collect": {"successes": 60, "episodes": 60, "out": "/x/collect", "seconds": 600},
            "dataset": {"episodes": 60, "steps": 8000}, "train": trained,
            "evaluate": demo.clock_summary(real, "real table\n"),
            "lockstep": demo.clock_summary(lock, "lockstep table\n")}


def test_the_report_shows_both_clocks_and_explains_a_gap_with_the_round_trips(tmp_path):
    run = demo.RunFolder.create(tmp_path, "slippery_handover",
                                demo.plan_for("slippery_handover", False, None, None, None, None))
    slow = [0.08] * 40 + [0.3] * 50 + [0.45] * 10  # a busy machine: most chunks late
    results = _results(_trials(4, trips=slow), _trials(9, clock="lockstep"))
    text = demo.write_report(run, results, None).read_text()
    assert "| real time (headline) | 5/10 | 4/10 | 0 | measured: median 300 ms" in text
    assert "| lockstep | 10/10 | 9/10 | 0 | modelled: each chunk used 1 control step" in text
    assert "more than 2 in 10: 4/10 successes on the real-time clock, 9/10 on the lockstep" in text
    assert "90th percentile 450 ms, longest 450 ms; 60% of 1000 took longer" in text
    assert "the sim does not wait for the policy" in text and "up to 5 control steps old" in text
    assert "WARNING" not in text
    assert "real table" in text and "lockstep table" in text
    # within 2 in 10 the clocks agree and nothing needs explaining
    near = demo.write_report(run, _results(_trials(7, trips=slow), _trials(9)), None).read_text()
    assert "| real time (headline) | 8/10 | 7/10 |" in near and "disagree" not in near
    # a real-time clock better by more than 2 with quick chunks: fresher observations
    quick = demo.clock_gap(*_pair(9, 5, [0.05] * 20))
    assert quick is not None and "fresher observations" in quick
    # no round trips recorded: said so, not guessed
    assert "recorded no chunk round trips" in demo.clock_gap(*_pair(2, 9, []))


def _pair(real: int, lock: int, trips: list[float]) -> tuple[dict, dict]:
    return (demo.clock_summary(_trials(real, trips=trips), ""),
            demo.clock_summary(_trials(lock, clock="lockstep"), ""))


def test_the_report_and_the_last_line_say_when_the_cap_cut_training_short(tmp_path, capsys):
    plan = demo.plan_for("slippery_handover", False, None, None, None, None)
    run = demo.RunFolder.create(tmp_path, "slippery_handover", plan)
    results = _results(_trials(6, trips=[0.07] * 10), _trials(7, clock="lockstep"), cap=True)
    text = demo.write_report(run, results, None).read_text()
    assert "WARNING: training was cut short by the 20-minute cap** at step 1500 of the " \
           "planned 2000" in text
    assert "trained for 1500 steps of the planned 2000" in text
    # a finished run resumed again skips every stage and prints the last line from the markers
    for name, summary in {**results, "report": {"report": str(run.path / "report.md")}}.items():
        run.mark(name, summary, 1.0)
    assert main(["demo", "--out", str(tmp_path), "--resume"]) == 0
    out = capsys.readouterr().out
    assert "skipping collect, dataset, train, evaluate, lockstep, report (finished)" in out
    assert "WARNING: training was cut short" in out
    line = json.loads(out.strip().splitlines()[-1])
    assert (line["successes"], line["lockstep_successes"], line["trials"]) == (6, 7, 10)
    assert line["cap_reached"] is True and line["planned_steps"] == 2000
    assert line["round_trip_median_s"] == 0.07 and line["run"] == str(run.path.resolve())
    assert {"task", "demos", "pickups", "train_minutes", "report"} <= set(line)


def test_round_trips_fall_back_to_each_trials_latency():
    stats = demo.round_trip_stats([{"latency_s": 0.2}, {"latency_s": float("nan")},
                                   {"latency_s": 0.05}])
    assert stats["chunks"] == 2 and stats["median_s"] == 0.125 and stats["late"] == 0.5
    assert demo.round_trip_stats([])["median_s"] is None


@pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")
def test_make_demo_resume_passes_resume():
    repo = Path(__file__).resolve().parents[1]

    def dry(*extra: str) -> str:
        return subprocess.run(["make", "-n", "demo", *extra], cwd=repo, capture_output=True,
                              text=True, timeout=60, check=True).stdout

    assert "hato demo --task slippery_handover --resume" in dry("RESUME=1")
    assert "--resume 20260101-000000" in dry("RESUME=20260101-000000")
    assert "--resume" not in dry()


def test_the_pipeline_trains_the_planned_steps_and_evaluates_both_clocks_on_the_same_seeds(
        tmp_path, monkeypatch, capsys):
    """The six stages wired together, each `hato` command replaced by a stand-in that writes
    what the real one would: the commands asked for, and the last line they add up to."""
    argvs: dict[str, list[str]] = {}

    def fake_run(self, name: str, argv: list[str]) -> str:
        argvs[name] = argv
        out = Path(argv[argv.index("--out") + 1])
        out.mkdir(parents=True, exist_ok=True)
        if name == "collect":
            (out / "bags" / "ep0").mkdir(parents=True)
            return json.dumps({"successes": 2, "episodes": 2, "seconds": 5, "out": str(out)})
        if name == "dataset":
            (out / "meta.json").write_text(json.dumps({"episodes": [0, 1], "num_steps": 300}))
            return ""
        if name == "train":
            return json.dumps({"checkpoint": str(out / "checkpoint"), "step": 2000,
                               "planned_steps": 2000, "cap_reached": False})
        seeds = [int(s) for s in argv[argv.index("--seeds") + 1:]] if "--seeds" in argv \
            else [10000, 10001]
        data = _trials(2 if name == "evaluate" else 1, n=2, trips=[0.06, 0.08])
        data["plan"]["seeds"] = seeds
        (out / "trials.json").write_text(json.dumps(data))
        (out / "table.md").write_text(f"{name} table\n")
        return ""

    monkeypatch.setattr(demo.Stages, "run", fake_run)
    assert main(["demo", "--out", str(tmp_path), "--episodes", "2", "--trials", "2"]) == 0
    train = argvs["train"]
    assert train[train.index("--max-steps") + 1] == "2000"
    assert train[train.index("--cap-minutes") + 1] == "20"
    assert "--max-minutes" not in train
    real, lock = argvs["evaluate"], argvs["lockstep"]
    assert real[real.index("--clock") + 1] == "real" and "--record" in real
    assert lock[lock.index("--clock") + 1] == "lockstep"
    assert lock[lock.index("--seeds") + 1:] == ["10000", "10001"]
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (line["successes"], line["lockstep_successes"], line["train_steps"]) == (2, 1, 2000)
    assert line["round_trip_median_s"] == 0.07 and line["cap_reached"] is False
    run = Path(line["run"])
    assert run.parent == tmp_path.resolve() and (tmp_path / "latest").resolve() == run
    assert Path(line["report"]) == run / "report.md"
    assert {p.name for p in (run / demo.MARKERS).iterdir()} == {
        f"{n}.json" for n in ("collect", "dataset", "train", "evaluate", "lockstep", "report")}
