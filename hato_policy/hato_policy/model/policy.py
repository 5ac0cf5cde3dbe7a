"""The visuotactile diffusion policy: observation encoder + conditional U-Net + DDPM / DDIM.

Everything here is in normalised units (actions in [-1, 1], low-dimensional observations
normalised, images raw); :mod:`hato_policy.runner` converts from and to real units.
``forward(batch)`` is the training loss (epsilon prediction, MSE), so DistributedDataParallel
wraps the policy directly; ``sample`` draws an action chunk, optionally continuing a committed
prefix by replacement inpainting. The sampler and its step count are inference settings:
``set_sampling`` changes them on a trained model (DDIM with a few steps instead of 15 DDPM steps
is the fast path for a clean-sample model).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import torch
import torch.nn.functional as F
from diffusers import DDIMScheduler, DDPMScheduler
from torch import nn

from hato_policy.config import PolicyConfig, check_sampling
from hato_policy.model.ddim import DdimSteps
from hato_policy.model.encoders import ObservationEncoder
from hato_policy.model.unet1d import ConditionalUnet1D


def make_scheduler(cfg: PolicyConfig) -> DDPMScheduler:
    d = cfg.diffusion
    return DDPMScheduler(num_train_timesteps=d.train_steps, beta_schedule=d.beta_schedule,
                         variance_type="fixed_small", clip_sample=d.clip_sample,
                         prediction_type=d.prediction_type, timestep_spacing=d.timestep_spacing)


def make_sample_scheduler(cfg: PolicyConfig, sampler: str, steps: int
                          ) -> DDPMScheduler | DDIMScheduler:
    """The inference scheduler with its timesteps set; DDIM shares the training noise schedule
    (and its final step lands on the clean sample: alpha_cumprod 1 past t = 0)."""
    d = cfg.diffusion
    check_sampling(sampler, steps, d.train_steps)
    if sampler == "ddpm":
        sched = make_scheduler(cfg)
    else:
        sched = DDIMScheduler(num_train_timesteps=d.train_steps, beta_schedule=d.beta_schedule,
                              clip_sample=d.clip_sample, prediction_type=d.prediction_type,
                              timestep_spacing=d.timestep_spacing, set_alpha_to_one=True)
    sched.set_timesteps(steps)
    return sched


# Samples trained without a prefix by a prefix-conditioned policy: with lengths uniform in
# 0..prefix_steps, row 0 would be learned from 1 sample in prefix_steps + 1 (a handover
# checkpoint trained so failed 17 of 20 trials with a 2-row prefix and 5 of 5 without).
FREE_FRACTION = 0.5


class SchedulerSteps:
    """A diffusers scheduler behind :class:`DdimSteps`' interface (DDPM: its steps draw noise)."""

    def __init__(self, sched: DDPMScheduler | DDIMScheduler) -> None:
        self.sched, self.timesteps = sched, sched.timesteps

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        return self.sched.add_noise(x0, noise, t)

    def step(self, i: int, model_output: torch.Tensor, x: torch.Tensor,
             generator: torch.Generator | None = None) -> torch.Tensor:
        return self.sched.step(model_output, self.timesteps[i], x, generator=generator
                               ).prev_sample


def sample_steps(sched: DDPMScheduler | DDIMScheduler) -> DdimSteps | SchedulerSteps:
    """The fast DDIM steps where they apply, else the scheduler's own."""
    if isinstance(sched, DDIMScheduler) and not sched.config.thresholding:
        return DdimSteps(sched)
    return SchedulerSteps(sched)


class DiffusionPolicy(nn.Module):
    def __init__(self, cfg: PolicyConfig, lowdim_dims: Mapping[str, int]) -> None:
        super().__init__()
        m = cfg.model
        missing = [f for f in m.lowdim_inputs if f not in lowdim_dims]
        if missing:
            raise ValueError(f"no dimension given for low-dimensional inputs {missing}")
        self.cfg = cfg
        self.horizon, self.action_dim = m.horizon, m.action_dim
        self.encoder = ObservationEncoder(
            {f: int(lowdim_dims[f]) for f in m.lowdim_inputs}, m.cameras, m.use_depth,
            m.crop_size, m.mlp_hidden, m.mlp_out, m.resnet.width, m.resnet.feature_dim)
        self.prefix_steps = int(m.prefix_steps)
        self.unet = ConditionalUnet1D(
            m.action_dim, self.encoder.feature_dim * m.obs_horizon, m.unet.dims,
            m.unet.kernel_size, m.unet.n_groups, m.unet.step_embed_dim,
            in_dim=m.action_dim + 1 if self.prefix_steps else None)
        self.noise_scheduler = make_scheduler(cfg)
        self.set_sampling(cfg.diffusion.sampler, cfg.diffusion.inference_steps)

    def set_sampling(self, sampler: str | None = None, steps: int | None = None) -> None:
        """Sample with ``sampler`` ("ddpm" | "ddim") and ``steps`` denoising steps from now on
        (None keeps the current one); the weights are untouched, so no retraining."""
        sampler = getattr(self, "sampler", None) if sampler is None else sampler
        steps = getattr(self, "inference_steps", None) if steps is None else steps
        self.sample_scheduler = make_sample_scheduler(self.cfg, str(sampler), steps)
        self.sample_steps = sample_steps(self.sample_scheduler)
        self.sampler, self.inference_steps = str(sampler), int(steps)

    def forward(self, batch: Mapping[str, object]) -> torch.Tensor:
        """batch: {"obs": {field: (B, To, ...)}, "action": (B, T, A)} -> scalar loss

        A prefix-conditioned policy sees each chunk's first 1..prefix_steps rows clean (drawn
        per sample) and learns the other rows only; a ``FREE_FRACTION`` of the samples has no
        prefix, so the first rows, which a prefix hides, are learned as often as the others.
        """
        action = batch["action"]
        assert isinstance(action, torch.Tensor)
        cond = self.encoder(batch["obs"])
        noise = torch.randn_like(action)
        t = torch.randint(0, self.noise_scheduler.config.num_train_timesteps,
                          (action.shape[0],), device=action.device)
        noisy = self.noise_scheduler.add_noise(action, noise, t)
        target = noise if self.cfg.diffusion.prediction_type == "epsilon" else action
        if not self.prefix_steps:
            return F.mse_loss(self.unet(noisy, t, cond), target)
        b = action.shape[0]
        lengths = torch.randint(1, self.prefix_steps + 1, (b,), device=action.device)
        lengths[torch.rand(b, device=action.device) < FREE_FRACTION] = 0
        mask = committed_mask(lengths, self.horizon, action.dtype)
        x = torch.cat([mask * action + (1 - mask) * noisy, mask], dim=-1)
        free = (1 - mask).expand_as(action)
        return ((self.unet(x, t, cond) - target) ** 2 * free).sum() / free.sum()

    @torch.no_grad()
    def sample(self, obs: Mapping[str, torch.Tensor], prefix: torch.Tensor | None = None,
               generator: torch.Generator | None = None) -> torch.Tensor:
        """obs: {field: (B, To, ...)}, prefix: (B, d, A) normalised -> (B, T, A) normalised.

        The observation is encoded once; every denoising step reuses its features.
        """
        return self.denoise(self.encoder(obs), prefix, generator)

    @torch.no_grad()
    def denoise(self, cond: torch.Tensor, prefix: torch.Tensor | None = None,
                generator: torch.Generator | None = None,
                net: Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor] | None
                = None) -> torch.Tensor:
        """cond: (B, cond_dim) encoded observations -> (B, T, A) normalised; ``net`` stands in
        for the U-Net (another backend of the same weights).

        With a prefix, a prefix-conditioned policy is given it clean, with its mask, at every
        denoising step (the first ``prefix_steps`` rows of a longer one); otherwise the first d
        actions are overwritten with the prefix noised to that step's level (replacement
        inpainting). After the last step the chunk starts with the prefix itself.
        """
        net = self.unet if net is None else net
        b = cond.shape[0]
        shape = (b, self.horizon, self.action_dim)
        x = torch.randn(shape, generator=generator, device=cond.device, dtype=cond.dtype)
        d = 0 if prefix is None else prefix.shape[1]
        if prefix is not None and (prefix.shape[0] != b or prefix.shape[2] != self.action_dim
                                   or not 0 <= d < self.horizon):
            raise ValueError(f"prefix must be (B, 0..{self.horizon - 1}, {self.action_dim}), "
                             f"got {tuple(prefix.shape)}")
        given = min(d, self.prefix_steps)
        mask = (committed_mask(torch.full((b,), given, device=x.device), self.horizon, x.dtype)
                if self.prefix_steps else None)  # the paper's network takes the actions alone
        steps = self.sample_steps
        for i, t in enumerate(steps.timesteps):
            if given:
                x[:, :given] = prefix[:, :given]
            elif d:
                eps = torch.randn(prefix.shape, generator=generator, device=x.device,
                                  dtype=x.dtype)
                x[:, :d] = steps.add_noise(prefix, eps, t.reshape(1))
            tt = torch.full((b,), int(t), device=x.device, dtype=torch.long)
            out = net(x if mask is None else torch.cat([x, mask], dim=-1), tt, cond)
            x = steps.step(i, out, x, generator)
        if d:
            x[:, :d] = prefix
        return x


def committed_mask(lengths: torch.Tensor, horizon: int, dtype: torch.dtype) -> torch.Tensor:
    """(B,) committed-prefix lengths -> (B, horizon, 1): 1 on each chunk's committed rows."""
    rows = torch.arange(horizon, device=lengths.device)
    return (rows[None, :] < lengths[:, None]).to(dtype)[..., None]
