"""The wall-clock cap of `hato train --max-steps N --cap-minutes M`: the planned steps decide the
result, the cap only stops a run that is too slow, and says so loudly."""

from __future__ import annotations

import json

import pytest
from hato_policy.train import TimeBudget, cap_warning

from hato.cli.main import main

from .conftest import TINY


def _walk(budget: TimeBudget, step_s: float, eval_cost: float = 0.0) -> tuple[int, float, set]:
    """Step a run as the training loop does; returns its last step, clock and schedule ends."""
    step, now, total, ends = budget.start_step, 0.0, budget.planned, set()
    while step < total:
        stop, total = budget.end(step, eval_cost, now)
        if stop:
            break
        ends.add(total)
        now += step_s
        step += 1
    return step, now, ends


def test_a_cap_stops_a_slow_run_but_never_moves_its_schedule():
    budget = TimeBudget(planned=1000, budget_s=None, t0=0.0, loop_t0=0.0, start_step=0,
                        cap_s=100.0)
    step, now, ends = _walk(budget, 1.0)
    assert ends == {1000}  # the cosine schedule keeps its planned end
    assert budget.stopped_by == "cap"
    # 100 s less the room for the final evaluation and save (5 % of the cap, then 2 s)
    assert 90 <= step <= 93 and 90.0 <= now <= 93.0
    # a measured evaluation that takes longer than 5 % widens the room it leaves
    slow_eval = TimeBudget(1000, None, 0.0, 0.0, 0, cap_s=100.0)
    assert _walk(slow_eval, 1.0, eval_cost=10.0)[0] <= 78


def test_a_cap_the_run_stays_within_changes_nothing():
    capped = TimeBudget(planned=500, budget_s=None, t0=0.0, loop_t0=0.0, start_step=0,
                        cap_s=600.0)
    step, _, ends = _walk(capped, 0.5)
    assert step == 500 and ends == {500} and capped.stopped_by is None
    # beside a time budget the budget, not the cap, fits the schedule to the time (and so ends
    # the run at its shortened schedule's end)
    both = TimeBudget(4000, 100.0, 0.0, 0.0, 0, cap_s=1000.0)
    step, now, ends = _walk(both, 0.1)
    assert both.stopped_by is None and step < 4000 and min(ends) < 4000 and now < 100.0


def test_the_cap_warning_names_the_steps_the_plan_and_the_pace():
    line = cap_warning(812, 2000, 20.0, 0.68)
    assert line.startswith("WARNING")
    assert "20-minute cap" in line and "step 812 of the planned 2000" in line
    assert "0.68 steps/s" in line


def _train(dataset, out, *extra: str) -> list[str]:
    sets = [a for s in TINY for a in ("--set", s)]
    return ["train", "--dataset", str(dataset), "--out", str(out), "--no-progress", *sets,
            *extra]


def test_train_warns_and_records_when_the_cap_cut_it_short(mapped_dataset, tmp_path, capsys):
    # a 3 s cap (less its room for the final save) cannot reach 100000 tiny steps
    assert main(_train(mapped_dataset, tmp_path / "capped", "--max-steps", "100000",
                       "--cap-minutes", "0.05")) == 0
    out, err = capsys.readouterr()
    line = json.loads(out.strip().splitlines()[-1])
    assert line["cap_reached"] is True and line["planned_steps"] == 100000
    assert line["step"] < 100000
    assert f"at step {line['step']} of the planned 100000" in err and "WARNING" in err
    assert (tmp_path / "capped" / "checkpoint" / "model.safetensors").is_file()


@pytest.mark.parametrize("cap", ["0", "-5", "nan"])
def test_train_refuses_a_cap_that_is_not_a_positive_number(cap, tmp_path, capsys):
    assert main(["train", "--dataset", str(tmp_path / "none"), "--cap-minutes", cap]) == 2
    err = capsys.readouterr().err
    assert "--cap-minutes must be a positive number of minutes" in err
    assert not (tmp_path / "none").exists()


def test_train_help_explains_the_cap(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--cap-minutes" in text and "does not depend on the machine's speed" in text
