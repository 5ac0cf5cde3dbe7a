"""The commands: hato train (budget, resume), hato eval mse, help texts."""

from __future__ import annotations

import json
import time

import pytest

from hato.cli.main import build_parser, main

from .conftest import TINY


def _sets(*extra: str) -> list[str]:
    out = []
    for s in (*TINY, *extra):
        out += ["--set", s]
    return out


def test_train_resume_and_eval_mse_from_the_command_line(mapped_dataset, tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--dataset", str(mapped_dataset), "--out", str(run),
                 "--max-steps", "6", "--no-progress", *_sets()]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["step"] == 6 and line["checkpoint"] == str(run / "checkpoint")
    assert line["planned_steps"] == 6 and line["cap_reached"] is False  # no cap, none reached
    assert {p.name for p in run.iterdir()} >= {"checkpoint", "history.json", "curves.png",
                                               "config.yaml"}
    # Resume: the config comes from the checkpoint, the step count continues.
    assert main(["train", "--dataset", str(mapped_dataset), "--resume", str(run),
                 "--max-steps", "9", "--no-progress"]) == 0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert line["step"] == 9
    hist = json.loads((run / "history.json").read_text())
    assert hist["eval_step"][-1] == 9 and len(hist["eval_step"]) == 2
    assert main(["eval", "mse", "--checkpoint", str(run), "--dataset", str(mapped_dataset),
                 "--samples", "16"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert res["split"] == "test" and res["samples"] == 16 and res["checkpoint_step"] == 9
    assert res["action_mse"] > 0 and res["baseline_mean_mse"] > 0
    # Asked for explicitly, the training split is evaluated; "all" mixes in trained-on
    # episodes and is refused as a held-out number.
    assert main(["eval", "mse", "--checkpoint", str(run), "--dataset", str(mapped_dataset),
                 "--split", "train", "--samples", "8"]) == 0
    capsys.readouterr()
    assert main(["eval", "mse", "--checkpoint", str(run), "--dataset", str(mapped_dataset),
                 "--split", "all"]) == 2
    assert "were trained on" in capsys.readouterr().err


def test_max_minutes_stops_cleanly_within_the_budget(mapped_dataset, tmp_path, capsys):
    run = tmp_path / "budget"
    t0 = time.monotonic()
    assert main(["train", "--dataset", str(mapped_dataset), "--out", str(run),
                 "--max-minutes", "0.1", "--no-progress", *_sets()]) == 0
    took = time.monotonic() - t0
    line = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert 0 < line["step"] < 200_000 and line["action_mse"] is not None
    assert took < 6 + 30  # the budget, plus start-up and the final evaluation on a busy host
    assert (run / "checkpoint" / "model.safetensors").is_file()


def test_bad_arguments_are_clear(mapped_dataset, tmp_path, capsys):
    assert main(["train", "--dataset", str(mapped_dataset), "--out", str(tmp_path / "x"),
                 "--set", "model.modality=smell"]) == 2
    assert "model.modality" in capsys.readouterr().err
    assert main(["train", "--dataset", str(tmp_path / "nothing"), "--out",
                 str(tmp_path / "y")]) == 2
    assert "meta.json" in capsys.readouterr().err


def test_help_texts_explain_the_commands():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert "torchrun" in sub.choices["train"].format_help()
    ev = sub.choices["eval"]
    assert "mse" in ev.format_help()
    with pytest.raises(SystemExit):
        parser.parse_args(["eval"])


def test_a_slow_start_does_not_cut_the_time_budget_short():
    """A time-boxed run whose first steps were slow (2 s each) pulls its schedule's end in;
    when the steps get faster (0.1 s) the end moves out again, up to the plan and never past
    it, and the run stops only when the budget is spent. Walked step by step as the training
    loop does: a loop that kept its shrunken end would stop at about step 380 of 600 s."""
    from hato_policy.train import TimeBudget

    budget = TimeBudget(planned=4000, budget_s=600.0, t0=0.0, loop_t0=0.0, start_step=0)
    step, now, total, ends = 0, 0.0, 4000, []
    while step < total:
        stop, total = budget.end(step, 0.0, now)
        if stop:
            break
        ends.append(total)
        now += 2.0 if step < 100 else 0.1
        step += 1
    assert min(ends) < 400  # the slow start pulled the end in
    assert now > 560.0  # and yet the run used its budget (less the room for the final save)
    assert 3000 < step <= 4000 and max(ends) <= 4000
    assert TimeBudget(1200, 600.0, 0.0, 0.0, 0).end(1000, 0.0, 20.0) == (False, 1200)
    assert TimeBudget(1200, None, 0.0, 0.0, 0).end(1000, 0.0, 1e6) == (False, 1200)
