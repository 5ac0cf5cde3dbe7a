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
