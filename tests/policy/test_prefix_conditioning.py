"""Committed-prefix conditioning: the network is trained to continue a plan already under way and
is given the committed rows, clean and marked, at every denoising step."""

from __future__ import annotations

import pytest
import torch
from hato_policy.model.policy import DiffusionPolicy, committed_mask

from .conftest import tiny_config
from .test_sampling import DIMS, obs_batch

LOWDIM = {f: DIMS[f] for f in ("eef_pose", "hand_joints", "touch")}


def test_the_mask_marks_each_chunks_committed_rows():
    m = committed_mask(torch.tensor([0, 2, 5]), 5, torch.float32)
    assert m.shape == (3, 5, 1)
    assert m[..., 0].tolist() == [[0] * 5, [1, 1, 0, 0, 0], [1] * 5]


@pytest.mark.parametrize("steps", [-1, 16])
def test_config_rejects_a_prefix_outside_the_horizon(steps):
    with pytest.raises(ValueError, match="model.prefix_steps must be in 0..15"):
        tiny_config(f"model.prefix_steps={steps}")


def test_the_network_sees_the_prefix_clean_and_marked_at_every_step():
    policy = DiffusionPolicy(tiny_config("model.prefix_steps=6"), DIMS).eval()
    assert policy.unet.in_dim == policy.action_dim + 1
    seen = []

    def net(x, t, cond):
        seen.append(x.clone())
        return policy.unet(x, t, cond)

    prefix = torch.rand(2, 8, policy.action_dim) * 2 - 1  # longer than prefix_steps
    cond = policy.encoder(obs_batch(policy))
    out = policy.denoise(cond, prefix, torch.Generator().manual_seed(0), net=net)
    assert len(seen) == policy.inference_steps
    a = policy.action_dim
    for x in seen:
        torch.testing.assert_close(x[:, :6, :a], prefix[:, :6])  # the first 6 given
        assert x[:, :6, a].eq(1).all() and x[:, 6:, a].eq(0).all()
    torch.testing.assert_close(out[:, :8], prefix)  # the chunk starts with all 8
    plain = DiffusionPolicy(tiny_config(), DIMS)
    assert plain.unet.in_dim == plain.action_dim  # the paper's network is unchanged


def _chunks(b: int, horizon: int, a: int, g: torch.Generator) -> torch.Tensor:
    """Chunks whose rows cannot be told from the observation, only from their first row: a
    random start per sample, then a fixed ramp."""
    start = torch.rand(b, 1, 1, generator=g).expand(b, 1, a) * 1.2 - 0.6
    ramp = torch.linspace(0, 0.3, horizon)[None, :, None]
    return start + ramp


def test_a_prefix_conditioned_policy_learns_to_continue_the_committed_rows():
    torch.manual_seed(0)
    cfg = tiny_config("model.modality=no_vision", "model.prefix_steps=4",
                      "model.unet.dims=[32,64]")
    policy = DiffusionPolicy(cfg, LOWDIM)
    opt = torch.optim.AdamW(policy.parameters(), lr=3e-3)
    g = torch.Generator().manual_seed(1)
    h, a = policy.horizon, policy.action_dim
    for _ in range(250):
        obs = {f: torch.randn(32, 1, d, generator=g) for f, d in LOWDIM.items()}
        loss = policy({"obs": obs, "action": _chunks(32, h, a, g)})
        opt.zero_grad()
        loss.backward()
        opt.step()
    policy.eval()
    obs = {f: torch.randn(64, 1, d, generator=g) for f, d in LOWDIM.items()}
    want = _chunks(64, h, a, g)
    gen = torch.Generator().manual_seed(2)
    free = policy.sample(obs, generator=gen)
    given = policy.sample(obs, want[:, :2], generator=gen)
    err_free = float(((free - want)[:, 2:] ** 2).mean())
    err_given = float(((given - want)[:, 2:] ** 2).mean())
    assert err_free > 0.08  # the start is not in the observation
    assert err_given < 0.2 * err_free, (err_given, err_free)
