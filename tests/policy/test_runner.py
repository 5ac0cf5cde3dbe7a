"""Checkpoints and the inference API: round trip, inpainting, input checks, mismatch errors."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch
from hato_policy.runner import PolicyRunner

from hato import rig
from hato.data import synthetic
from hato.data.dataset import load
from hato_policy import checkpoint

from .conftest import tiny_config


def real_obs(runner: PolicyRunner, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    obs = runner.zero_observation()
    for f, x in obs.items():
        if x.dtype == np.uint8:
            obs[f] = rng.integers(0, 256, size=x.shape, dtype=np.uint8)
        else:
            obs[f] = rng.uniform(0, 50, size=x.shape).astype(np.float32)
    return obs


def test_runner_exposes_the_contract(tiny_checkpoint, mapped_dataset):
    r = PolicyRunner.from_checkpoint(tiny_checkpoint, device="cpu")
    data = load(mapped_dataset)
    assert r.horizon == 16 and r.action_dim == rig.ACTION_DIM
    assert r.obs_fields == ["eef_pose", "hand_joints", "touch", "rgb_left_wrist",
                            "rgb_right_wrist", "rgb_head"]
    assert r.image_size == (24, 32) and r.control_rate_hz == 10.0
    assert r.train_seeds == sorted(1000 + e for e in data.split["train"])
    assert r.task == "mapped"
    r.warmup()
    a = r.predict(real_obs(r), seed=1)
    assert a.shape == (16, 24) and a.dtype == np.float32 and np.all(np.isfinite(a))
    # Run directory and checkpoint directory both load.
    assert PolicyRunner.from_checkpoint(tiny_checkpoint.parent).obs_fields == r.obs_fields


def test_checkpoint_round_trip_gives_identical_predictions(tiny_checkpoint, tmp_path):
    ck = checkpoint.load(tiny_checkpoint)
    policy = ck.build_policy()
    copy = checkpoint.save(tmp_path / "copy", config=ck.config, lowdim_dims=ck.lowdim_dims,
                           ema_model=policy, normalizer=ck.normalizer, dataset=ck.dataset,
                           step=ck.step)
    a, b = PolicyRunner.from_checkpoint(tiny_checkpoint), PolicyRunner.from_checkpoint(copy)
    for k, v in a.policy.state_dict().items():
        assert torch.equal(v, b.policy.state_dict()[k])
    obs = real_obs(a)
    np.testing.assert_array_equal(a.predict(obs, seed=7), b.predict(obs, seed=7))
    assert not np.array_equal(a.predict(obs, seed=7), a.predict(obs, seed=8))
    files = {p.name for p in tiny_checkpoint.iterdir()}
    assert files == {"model.safetensors", "config.json", "stats.json",
                     "train_state.safetensors", "train_state.json"}
    assert not list(tiny_checkpoint.parent.glob("**/*.pt")) and not list(
        tiny_checkpoint.parent.glob("**/*.pkl"))


def test_normalisation_round_trip_through_the_checkpoint(tiny_checkpoint, mapped_dataset):
    ck = checkpoint.load(tiny_checkpoint)
    data = load(mapped_dataset)
    act = np.asarray(data.arrays["action"][:50], dtype=np.float64)
    y = ck.normalizer.normalize("action", act)
    np.testing.assert_allclose(ck.normalizer.unnormalize("action", y), act, atol=1e-9)
    assert ck.normalizer.state_dict() == data.normalizer.state_dict()


@pytest.mark.parametrize("d", [1, 5, 15])
def test_inpainting_keeps_the_committed_prefix(tiny_checkpoint, d):
    r = PolicyRunner.from_checkpoint(tiny_checkpoint)
    obs = real_obs(r)
    free = r.predict(obs, seed=3)
    prefix = free[::-1][:d] + 0.05  # some committed actions, not what it would pick itself
    a = r.predict(obs, prefix=prefix, seed=3)
    assert a.shape == (16, 24)
    np.testing.assert_array_equal(a[:d], prefix.astype(np.float32))
    assert np.all(np.isfinite(a[d:]))
    # The prefix steers the rest: with the same noise seed, the free part changes.
    assert not np.allclose(a[d:], free[d:])
    np.testing.assert_array_equal(r.predict(obs, prefix=prefix[:0], seed=3), free)


@pytest.mark.parametrize("sampler, steps", [("ddpm", 15), ("ddim", 4)])
def test_inpainting_noises_the_prefix_at_every_step(tiny_checkpoint, monkeypatch, sampler, steps):
    """At each denoising step the model sees the prefix noised to that step's level."""
    r = PolicyRunner.from_checkpoint(tiny_checkpoint, sampler=sampler, steps=steps)
    seen = []
    unet_forward = r.policy.unet.forward

    def spy(x, t, cond):
        seen.append((int(t[0]), x[0, :2].clone()))
        return unet_forward(x, t, cond)

    monkeypatch.setattr(r.policy.unet, "forward", spy)
    prefix = np.zeros((2, 24), dtype=np.float32)
    r.predict(real_obs(r), prefix=prefix, seed=0)
    target = r.normalizer.normalize("action", prefix.astype(np.float64))
    sched = r.policy.sample_scheduler
    assert [t for t, _ in seen] == sched.timesteps.tolist()
    errs = [float((x.numpy() - target).std()) for _, x in seen]
    abar = sched.alphas_cumprod[sched.timesteps]
    expected = (1 - abar).sqrt().numpy()  # noise scale at each step
    np.testing.assert_allclose(errs, expected, rtol=0.5, atol=0.02)
    assert errs[0] > 0.8 and errs[-1] < 0.5  # last: t = 6 (DDPM 15) or t = 24 (DDIM 4)


def test_predict_rejects_bad_observations(tiny_checkpoint):
    r = PolicyRunner.from_checkpoint(tiny_checkpoint)
    obs = real_obs(r)
    with pytest.raises(ValueError, match="touch"):
        r.predict({k: v for k, v in obs.items() if k != "touch"})
    with pytest.raises(ValueError, match="rgb_head.*shape"):
        r.predict({**obs, "rgb_head": np.zeros((10, 10, 3), np.uint8)})
    with pytest.raises(ValueError, match="rgb_head.*uint8"):
        r.predict({**obs, "rgb_head": obs["rgb_head"].astype(np.float32)})
    bad = obs["eef_pose"].copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="eef_pose.*NaN"):
        r.predict({**obs, "eef_pose": bad})
    with pytest.raises(ValueError, match="prefix"):
        r.predict(obs, prefix=np.zeros((16, 24)))
    with pytest.raises(ValueError, match="prefix"):
        r.predict(obs, prefix=np.zeros((2, 23)))
    with pytest.raises(ValueError, match="prefix.*NaN"):
        r.predict(obs, prefix=np.full((2, 24), np.nan))


def test_images_of_the_dataset_size_are_resized_for_the_network(tiny_checkpoint, tmp_path):
    """A model at a smaller network size than the dataset's images resizes them itself."""
    from hato_policy.train import train

    ds = synthetic.write_mapped_dataset(tmp_path / "big", episodes=4, steps=20,
                                        image_size=(40, 48), cameras=("head",))
    cfg = tiny_config("model.modality=third_view_only")
    path = train(cfg, ds, tmp_path / "run", max_steps=2, progress=False, log=lambda s: None)
    r = PolicyRunner.from_checkpoint(path)
    assert r.image_size == (40, 48)
    assert r.predict(real_obs(r)).shape == (16, 24)


def test_mismatches_are_clear_errors(tiny_checkpoint, mapped_dataset, tmp_path):
    from hato_policy.evaluation import evaluate_mse
    from hato_policy.train import train

    # A dataset without the wrist cameras cannot feed the all-modality model.
    other = synthetic.write_mapped_dataset(tmp_path / "headonly", episodes=4, steps=20,
                                           image_size=(24, 32), cameras=("head",))
    with pytest.raises(ValueError, match="rgb_left_wrist"):
        evaluate_mse(tiny_checkpoint, other)
    with pytest.raises(ValueError, match="rgb_left_wrist"):
        train(tiny_config(), other, tmp_path / "r1", max_steps=1, progress=False)
    # Another image size: named.
    small = synthetic.write_mapped_dataset(tmp_path / "small", episodes=4, steps=20,
                                           image_size=(20, 24))
    with pytest.raises(ValueError, match="image_size"):
        evaluate_mse(tiny_checkpoint, small)
    # Resuming with another model config names the field.
    with pytest.raises(ValueError, match="model.unet.dims"):
        train(tiny_config("model.unet.dims=[16,48]"), mapped_dataset, tmp_path / "r2",
              max_steps=12, progress=False, resume=tiny_checkpoint)
    # Resuming on a dataset with other statistics names them.
    shifted = synthetic.write_mapped_dataset(tmp_path / "shifted", seed=5)
    with pytest.raises(ValueError, match="statistics differ"):
        train(tiny_config(), shifted, tmp_path / "r3", max_steps=12, progress=False,
              resume=tiny_checkpoint)
    # Statistics that do not fit the model: named on load.
    broken = tmp_path / "broken"
    shutil.copytree(tiny_checkpoint, broken)
    stats = json.loads((broken / "stats.json").read_text())
    del stats["touch"]
    (broken / "stats.json").write_text(json.dumps(stats))
    with pytest.raises(ValueError, match="touch"):
        PolicyRunner.from_checkpoint(broken)
    # Weights of another shape: named.
    cfg = json.loads((tiny_checkpoint / "config.json").read_text())
    cfg["config"]["model"]["mlp_out"] = 8
    shutil.rmtree(broken)
    shutil.copytree(tiny_checkpoint, broken)
    (broken / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(ValueError, match="weights do not match"):
        PolicyRunner.from_checkpoint(broken)
    with pytest.raises(FileNotFoundError, match="not a checkpoint"):
        PolicyRunner.from_checkpoint(tmp_path)
