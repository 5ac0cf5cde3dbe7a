"""The denoising sampler (DDPM / DDIM) and its step count: config, model, runner and server."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hato_policy.config import PolicyConfig, load_config
from hato_policy.layout import dataset_layout, lowdim_dims
from hato_policy.model.policy import DiffusionPolicy
from hato_policy.runner import PolicyRunner

from hato.data.dataset import load
from hato.graph import Parameter
from hato_policy import checkpoint

from .conftest import tiny_config

DIMS = {"eef_pose": 12, "hand_joints": 12, "touch": 60}


def obs_batch(policy: DiffusionPolicy, b: int = 2) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    out = {f: torch.randn(b, 1, d, generator=g) for f, d in DIMS.items()}
    h, w = policy.cfg.model.image_size
    for cam in policy.cfg.model.cameras:
        out[f"rgb_{cam}"] = torch.randint(0, 256, (b, 1, 3, h, w), generator=g,
                                          dtype=torch.uint8)
    return out


@pytest.fixture(scope="module")
def policy() -> DiffusionPolicy:
    torch.manual_seed(0)  # the same weights whichever tests ran before
    return DiffusionPolicy(tiny_config(), DIMS).eval()


def save_fresh_checkpoint(folder, dataset, *overrides: str):
    """A tiny checkpoint of initial weights (sampling needs no training; this skips it)."""
    data = load(dataset)
    cfg = tiny_config(*overrides)
    torch.manual_seed(0)
    return checkpoint.save(folder / "checkpoint", config=cfg, lowdim_dims=lowdim_dims(cfg, data),
                           ema_model=DiffusionPolicy(cfg, lowdim_dims(cfg, data)),
                           normalizer=data.normalizer, dataset=dataset_layout(cfg, data), step=0)


@pytest.fixture(scope="module")
def fresh_checkpoint(mapped_dataset, tmp_path_factory):
    return save_fresh_checkpoint(tmp_path_factory.mktemp("fresh"), mapped_dataset)


@pytest.mark.parametrize("override, match", [
    ("diffusion.sampler=euler", "diffusion.sampler must be one of"),
    ("diffusion.inference_steps=0", r"inference_steps must be an integer in 1\.\.100"),
    ("diffusion.inference_steps=101", r"inference_steps must be an integer in 1\.\.100"),
])
def test_config_rejects_bad_sampling(override, match):
    with pytest.raises(ValueError, match=match):
        tiny_config(override)


def test_config_takes_a_sampler_and_old_configs_were_ddpm():
    assert tiny_config("diffusion.sampler=ddim").diffusion.sampler == "ddim"
    old = load_config("paper").to_dict()
    del old["diffusion"]["sampler"]  # a checkpoint written before the field existed
    assert PolicyConfig.from_dict(old).diffusion.sampler == "ddpm"
    assert load_config("paper").diffusion.sampler == "ddpm"
    fast = load_config("cpu-small").diffusion  # the measured fast path (docs/policy.md)
    assert (fast.sampler, fast.inference_steps) == ("ddim", 4)


def test_set_sampling_switches_scheduler_and_validates(policy):
    policy.set_sampling("ddim", 4)
    assert policy.sample_scheduler.timesteps.tolist() == [99, 74, 49, 24]  # trailing
    assert (policy.sampler, policy.inference_steps) == ("ddim", 4)
    policy.set_sampling(steps=2)  # keeps the sampler
    assert (policy.sampler, policy.inference_steps) == ("ddim", 2)
    for bad in [("ddim", 0), ("ddim", 101), ("plms", 4), ("ddim", 2.5)]:
        with pytest.raises(ValueError):
            policy.set_sampling(*bad)
    assert (policy.sampler, policy.inference_steps) == ("ddim", 2)  # a refusal changes nothing
    policy.set_sampling("ddpm", 15)
    assert len(policy.sample_scheduler.timesteps) == 15


@pytest.mark.parametrize("sampler, steps", [("ddpm", 15), ("ddim", 1), ("ddim", 4),
                                            ("ddim", 15)])
def test_chunks_are_deterministic_given_a_seed_and_well_shaped(policy, sampler, steps):
    policy.set_sampling(sampler, steps)
    obs = obs_batch(policy)
    draws = [policy.sample(obs, generator=torch.Generator().manual_seed(s)) for s in (3, 3, 4)]
    assert draws[0].shape == (2, 16, 24)
    assert torch.equal(draws[0], draws[1])
    assert not torch.equal(draws[0], draws[2])  # the initial noise still differs
    if sampler == "ddim" and 100 % steps == 0:  # the last step lands on the clean sample,
        assert draws[0].abs().max() <= 1.0 + 1e-6  # which clip_sample keeps in range


def test_ddim_keeps_the_inpainted_prefix(policy):
    policy.set_sampling("ddim", 3)
    obs = obs_batch(policy, 1)
    prefix = torch.full((1, 4, 24), 0.25)
    x = policy.sample(obs, prefix, torch.Generator().manual_seed(0))
    assert torch.equal(x[:, :4], prefix) and torch.isfinite(x).all()


def test_runner_overrides_sampling_at_load_time(fresh_checkpoint):
    r = PolicyRunner.from_checkpoint(fresh_checkpoint, sampler="ddim", steps=3)
    assert r.sampling == {"sampler": "ddim", "inference_steps": 3}
    obs = r.zero_observation()
    a = r.predict(obs, seed=1)
    assert a.shape == (16, 24) and np.all(np.isfinite(a))
    np.testing.assert_array_equal(a, r.predict(obs, seed=1))
    ref = PolicyRunner.from_checkpoint(fresh_checkpoint)
    assert ref.sampling == {"sampler": "ddim", "inference_steps": 4}  # the checkpoint's
    with pytest.raises(ValueError, match="inference_steps"):
        PolicyRunner.from_checkpoint(fresh_checkpoint, steps=500)
    with pytest.raises(ValueError, match="backend"):
        PolicyRunner.from_checkpoint(fresh_checkpoint, backend="tensorrt")


@pytest.mark.graph
def test_server_parameters_override_the_checkpoints_sampling(graph_context, fresh_checkpoint):
    from hato_policy.inference_server import InferenceServer, status_values

    runner = PolicyRunner.from_checkpoint(fresh_checkpoint)
    server = InferenceServer(runner=runner, parameter_overrides=[
        Parameter("nice", value=0), Parameter("sampler", value="ddim"),
        Parameter("inference_steps", value=2)])
    try:
        assert runner.sampling == {"sampler": "ddim", "inference_steps": 2}
        server.chunk_times.append(0.004)
        assert server.sampling() == {"sampler": "ddim", "inference_steps": 2,
                                     "backend": "torch"}
        assert server.chunk_ms() == pytest.approx(4.0)
        sent = []
        server.pub_status.publish = sent.append
        server.publish_status()
        values = status_values(sent[-1])
        assert (values["sampler"], values["inference_steps"], values["backend"],
                values["chunk_ms"]) == ("ddim", "2", "torch", "4")
    finally:
        server.close()
        server.destroy_node()
    for bad, match in [(("sampler", "plms"), "sampler must be one of"),
                       (("inference_steps", -1), "inference_steps must be >= 0"),
                       (("backend", "gpu"), "backend must be one of")]:
        with pytest.raises(ValueError, match=match):
            InferenceServer(runner=runner, parameter_overrides=[
                Parameter("nice", value=0), Parameter(bad[0], value=bad[1])])
