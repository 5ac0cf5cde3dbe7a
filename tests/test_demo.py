"""`hato demo`'s orchestration: plans, stage summaries, and a failing stage that names itself."""

from __future__ import annotations

import sys

import pytest

from hato.cli import demo


def test_quick_plan_fits_a_laptop_and_full_plan_is_the_papers():
    quick = demo.plan_for("slippery_handover", False, None, None, None)
    assert quick.preset == "cpu-small" and quick.train_minutes and quick.trials == 10
    full = demo.plan_for("wine_pouring", True, None, None, None)
    assert full.preset == "paper" and full.episodes == 300 and full.train_minutes is None
    assert full.image_size == (240, 320)
    custom = demo.plan_for("block_stacking", False, 7, 2.5, 3)
    assert (custom.episodes, custom.train_minutes, custom.trials) == (7, 2.5, 3)
    # recorded with a 240x320 camera's field of view, stored at the network's size
    assert quick.cameras == (120, 160) and quick.image_size == (64, 80)
    assert full.cameras == (240, 320)
    small = demo.plan_for("slippery_handover", False, None, None, None, (64, 80))
    assert small.cameras == small.image_size == (64, 80)
    with pytest.raises(ValueError, match="record size"):
        demo.plan_for("slippery_handover", False, None, None, None, (0, 160))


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
