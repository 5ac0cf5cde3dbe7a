"""hato study datasize|modality: one run per subset / modality set, a table and a plot."""

from __future__ import annotations

import json

from hato.cli.main import main

from .conftest import TINY


def test_datasize_and_modality_studies(mapped_dataset, tmp_path, capsys):
    sets = []
    for s in TINY:
        sets += ["--set", s]
    out = tmp_path / "size"
    assert main(["study", "datasize", "--dataset", str(mapped_dataset), "--out", str(out),
                 "--max-steps", "2", "--sizes", "2,4", "--no-progress", *sets]) == 0
    rows = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["rows"]
    assert [r["demos"] for r in rows] == [2, 4]
    assert [r["train_episodes"] for r in rows] == [2, 4]
    assert all(r["action_mse"] > 0 for r in rows)
    assert (out / "study.png").stat().st_size > 1000
    assert "| 4 |" in (out / "study.md").read_text()
    out = tmp_path / "mod"
    assert main(["study", "modality", "--dataset", str(mapped_dataset), "--out", str(out),
                 "--max-steps", "2", "--modalities", "no_vision,eef_only", "--no-progress",
                 *sets]) == 0
    rows = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["rows"]
    assert [r["modality"] for r in rows] == ["no_vision", "eef_only"]
    cfg = json.loads((out / "eef_only" / "checkpoint" / "config.json").read_text())
    assert cfg["config"]["model"]["modality"] == "eef_only"
    assert (out / "study.png").is_file()
    assert main(["study", "modality", "--dataset", str(mapped_dataset), "--out", str(out),
                 "--modalities", "smell", "--max-steps", "1"]) == 2
    assert "smell" in capsys.readouterr().err
