"""A real learning signal: training drives held-out ActionMSE far below predicting the mean."""

from __future__ import annotations

import json

from hato_policy.evaluation import evaluate_mse
from hato_policy.train import train

from .conftest import tiny_config


def test_training_beats_the_mean_on_held_out_episodes(mapped_dataset, tmp_path):
    # The mapped dataset's future actions are a known function of the current EEF pose and hand
    # joints; images and touch are noise. Held-out episodes have unseen start states.
    cfg = tiny_config("model.modality=no_vision", "model.mlp_hidden=64", "model.mlp_out=32",
                      "model.unet.dims=[32,64]", "train.batch_size=32",
                      "train.eval_every=150", "train.eval_samples=120")
    path = train(cfg, mapped_dataset, tmp_path / "run", max_steps=300, progress=False,
                 log=lambda s: None)
    history = json.loads((tmp_path / "run" / "history.json").read_text())
    baseline = history["baseline_mean_mse"]
    final = history["action_mse"][-1]
    assert baseline > 0.05
    assert final < 0.4 * baseline, (final, baseline)
    assert history["loss"][-1] < 0.5 * history["loss"][0]
    # hato eval mse measures the same thing from the checkpoint alone.
    result = evaluate_mse(path, mapped_dataset, "test", samples=120)
    assert abs(result["action_mse"] - final) < 0.2 * final + 1e-4
    assert abs(result["baseline_mean_mse"] - baseline) < 1e-6
    assert (tmp_path / "run" / "curves.png").stat().st_size > 1000


def test_training_threads_are_the_cores_left_free_measured_now(monkeypatch):
    import os

    from hato_policy import train as train_mod

    monkeypatch.setattr(os, "cpu_count", lambda: 2)
    samples = iter([(100.0, 1000.0), (150.0, 1100.0)])  # half the CPU time busy meanwhile
    assert train_mod.busy_cores(0.0, lambda: next(samples)) == 1.0
    # the 1-minute load average only when /proc/stat cannot be read
    monkeypatch.setattr(os, "getloadavg", lambda: (1.7, 0.0, 0.0))
    assert train_mod.busy_cores(0.0, lambda: None) == 1.7
    assert train_mod.training_threads(busy=1.0) == 1
    assert train_mod.training_threads(busy=1.7) == 1  # a busy machine: never fewer than one
    assert train_mod.training_threads(3) == 3  # asked for: as asked
    monkeypatch.setattr(train_mod.torch, "get_num_threads", lambda: 8)
    assert train_mod.training_threads(busy=0.1) == 2  # an idle 2-core machine: both cores
