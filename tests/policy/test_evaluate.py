"""hato eval sim without a graph: seed choice and overlap refusal, table, JSON and plot."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hato_policy.evaluate import (
    DEFAULT_SEED_START,
    EvalPlan,
    Trial,
    choose_seeds,
    table_markdown,
    write_results,
)


def test_default_seeds_skip_the_training_seeds():
    train = {DEFAULT_SEED_START, DEFAULT_SEED_START + 2}
    assert choose_seeds(3, train) == [DEFAULT_SEED_START + 1, DEFAULT_SEED_START + 3,
                                      DEFAULT_SEED_START + 4]


def test_seeds_the_checkpoint_was_trained_on_are_refused_unless_forced():
    train = set(range(0, 60))
    with pytest.raises(ValueError, match=r"seeds \[50, 51, 52, 53, 54\] were used to train"):
        choose_seeds(5, train, start=50)
    with pytest.raises(ValueError, match="were used to train"):
        choose_seeds(2, train, explicit=[7, 100])
    assert choose_seeds(2, train, explicit=[7, 100], force=True) == [7, 100]
    assert choose_seeds(3, train, start=60) == [60, 61, 62]


def test_bad_seed_requests_are_named():
    with pytest.raises(ValueError, match="at least 1"):
        choose_seeds(0, set())
    with pytest.raises(ValueError, match="gives 1 seeds for 2"):
        choose_seeds(2, set(), explicit=[3])
    with pytest.raises(ValueError, match="repeat"):
        choose_seeds(2, set(), explicit=[3, 3])


def test_results_are_a_table_json_and_a_plot(tmp_path):
    plan = EvalPlan(["runs/full", "runs/no_touch"], ["mean", "inpaint"], "block_stacking",
                    [11, 12], out=str(tmp_path))
    trials = [Trial("runs/full", "mean", 11, True, True, "success"),
              Trial("runs/full", "mean", 12, True, False, "time_limit"),
              Trial("runs/no_touch", "mean", 11, False, False, "fault: node policy_node died"),
              Trial("runs/no_touch", "mean", 12, True, False, "time_limit")]
    write_results(plan, trials, 45.0)
    table = (tmp_path / "table.md").read_text()
    assert "| full | mean | 2/2 | 1/2 | 0 |" in table
    assert "| no_touch | mean | 1/2 | 0/2 | 1 |" in table
    assert "clock real" in table and "seeds 11..12" in table
    data = json.loads((tmp_path / "trials.json").read_text())
    assert len(data["trials"]) == 4 and data["trials"][1]["end"] == "time_limit"
    assert data["summary"][0]["success"] == 1
    assert (tmp_path / "results.png").stat().st_size > 1000
    assert table == table_markdown(plan, trials, 45.0)


def test_the_sim_renders_at_the_size_the_training_images_were_recorded_at():
    from hato_policy.evaluate import DeployGraph
    from hato_policy.layout import source_image_size

    eps = [{"source_image_size": {"head": [240, 320], "left_wrist": [240, 320]}},
           {"source_image_size": {"head": [240, 320]}}, {"source_image_size": {"head": [120, 160]}},
           {}]
    assert source_image_size(eps) == {"head": [240, 320], "left_wrist": [240, 320]}
    fields = ["eef_pose", "rgb_head"]
    plan = EvalPlan(["ck"], ["mean"], "slippery_handover", [1], obs_spec={"ck": (fields, (64, 80))},
                    render_size={"ck": (240, 320)})
    params = DeployGraph(plan, "ck", "mean", Path("logs"))._camera_params()
    assert (params["camera_height"], params["camera_width"]) == (240, 320)
    assert params["camera_names"] == ["head"]
    assert "cameras rendered at 240x320" in table_markdown(plan, [], 30.0)
    plan.render_size = {}  # an older checkpoint: the network size
    params = DeployGraph(plan, "ck", "mean", Path("logs"))._camera_params()
    assert (params["camera_height"], params["camera_width"]) == (64, 80)


def test_auto_resolves_per_checkpoint_and_each_mode_runs_once():
    plan = EvalPlan(["old", "new"], ["auto", "mean", "inpaint"], "slippery_handover", [1],
                    prefix_steps={"new": 10})
    assert plan.combos() == [("old", "mean"), ("old", "inpaint"), ("new", "inpaint"),
                             ("new", "mean")]
