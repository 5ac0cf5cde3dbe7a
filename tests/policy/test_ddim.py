"""DdimSteps takes diffusers' DDIM steps with its coefficients computed once: every step and a
whole chunk must agree with the scheduler's own."""

from __future__ import annotations

import pytest
import torch
from diffusers import DDIMScheduler
from hato_policy.model.ddim import DdimSteps
from hato_policy.model.policy import DiffusionPolicy, SchedulerSteps

from .conftest import tiny_config
from .test_sampling import DIMS, obs_batch

ATOL = 1e-5


def _scheduler(prediction_type: str, clip: bool, spacing: str, steps: int) -> DDIMScheduler:
    s = DDIMScheduler(num_train_timesteps=100, beta_schedule="squaredcos_cap_v2",
                      clip_sample=clip, prediction_type=prediction_type,
                      timestep_spacing=spacing, set_alpha_to_one=True)
    s.set_timesteps(steps)
    return s


@pytest.mark.parametrize("prediction_type", ["epsilon", "sample", "v_prediction"])
@pytest.mark.parametrize("clip", [True, False])
@pytest.mark.parametrize("spacing", ["trailing", "leading", "linspace"])
@pytest.mark.parametrize("steps", [1, 2, 4, 15])
def test_every_step_is_diffusers_ddim_step(prediction_type, clip, spacing, steps):
    sched = _scheduler(prediction_type, clip, spacing, steps)
    fast = DdimSteps(sched)
    assert fast.timesteps.tolist() == sched.timesteps.tolist()
    g = torch.Generator().manual_seed(steps)
    x = torch.randn(3, 16, 24, generator=g)
    for i, t in enumerate(sched.timesteps):
        out = 2.0 * torch.randn(x.shape, generator=g)  # far outside [-1, 1]: clipping matters
        want = sched.step(out, t, x).prev_sample
        got = fast.step(i, out, x)
        torch.testing.assert_close(got, want, atol=ATOL, rtol=0)
        noise = torch.randn(x.shape, generator=g)
        torch.testing.assert_close(fast.add_noise(x, noise, t.reshape(1)),
                                   sched.add_noise(x, noise, t.reshape(1)), atol=ATOL, rtol=0)
        x = want


def test_a_scheduler_that_is_not_set_or_thresholds_is_refused():
    with pytest.raises(ValueError, match="set_timesteps"):
        DdimSteps(DDIMScheduler(num_train_timesteps=100))
    s = DDIMScheduler(num_train_timesteps=100, thresholding=True)
    s.set_timesteps(4)
    with pytest.raises(ValueError, match="thresholding"):
        DdimSteps(s)


@pytest.mark.parametrize("prefix_len", [0, 3])
def test_a_chunk_is_the_scheduler_loops_chunk(prefix_len):
    """The policy's DDIM chunk, with and without an inpainted prefix, against the same loop on
    the diffusers scheduler (same noise: eta 0 draws none in the steps)."""
    policy = DiffusionPolicy(tiny_config("diffusion.sampler=ddim",
                                         "diffusion.inference_steps=4"), DIMS).eval()
    assert isinstance(policy.sample_steps, DdimSteps)
    obs = obs_batch(policy)
    prefix = (torch.rand(2, prefix_len, policy.action_dim) * 2 - 1) if prefix_len else None
    fast = policy.sample(obs, prefix, torch.Generator().manual_seed(7))
    policy.sample_steps = SchedulerSteps(policy.sample_scheduler)
    try:
        slow = policy.sample(obs, prefix, torch.Generator().manual_seed(7))
    finally:
        policy.set_sampling()
    torch.testing.assert_close(fast, slow, atol=ATOL, rtol=0)
    if prefix is not None:
        torch.testing.assert_close(fast[:, :prefix_len], prefix)
    assert isinstance(policy.sample_steps, DdimSteps)


def test_ddpm_keeps_the_scheduler_steps():
    policy = DiffusionPolicy(tiny_config("diffusion.sampler=ddpm"), DIMS).eval()
    assert isinstance(policy.sample_steps, SchedulerSteps)
