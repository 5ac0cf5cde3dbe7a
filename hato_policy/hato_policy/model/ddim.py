"""Deterministic DDIM steps (eta 0) on coefficients computed once per schedule.

diffusers' ``DDIMScheduler.step`` looks up the alphas, computes the variance and builds an output
object on every call: about 0.25 ms a step on a CPU, as much as one U-Net pass of the small
model, four times per chunk. The arithmetic here is the same step (predicted clean sample,
optional clipping, the direction to x_t), with the square roots taken once; the tests hold every
step to diffusers' within 1e-5.
"""

from __future__ import annotations

import torch
from diffusers import DDIMScheduler


class DdimSteps:
    """``step(i, model_output, x)``: the sample after denoising step ``i`` of ``timesteps``."""

    def __init__(self, sched: DDIMScheduler) -> None:
        cfg = sched.config
        if cfg.thresholding:
            raise ValueError("DdimSteps does not implement dynamic thresholding")
        if cfg.prediction_type not in ("epsilon", "sample", "v_prediction"):
            raise ValueError(f"unknown prediction_type {cfg.prediction_type!r}")
        if sched.num_inference_steps is None:
            raise ValueError("set the scheduler's timesteps first (set_timesteps)")
        self.prediction_type = str(cfg.prediction_type)
        self.clip = float(cfg.clip_sample_range) if cfg.clip_sample else None
        self.timesteps = sched.timesteps.clone()
        ac = sched.alphas_cumprod
        self._alphas_cumprod = ac
        stride = cfg.num_train_timesteps // sched.num_inference_steps
        self._coefficients = []
        for t in self.timesteps.tolist():
            a = ac[t]
            a_prev = ac[t - stride] if t - stride >= 0 else sched.final_alpha_cumprod
            self._coefficients.append(
                (float(a ** 0.5), float((1 - a) ** 0.5), float(a_prev ** 0.5),
                 float((1 - a_prev) ** 0.5)))

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """``x0`` noised to the level of timestep ``t`` (as the scheduler's ``add_noise``)."""
        a = self._alphas_cumprod[int(t.reshape(-1)[0])]
        return float(a ** 0.5) * x0 + float((1 - a) ** 0.5) * noise

    def step(self, i: int, model_output: torch.Tensor, x: torch.Tensor,
             generator: torch.Generator | None = None) -> torch.Tensor:
        """The sample after step ``i``; eta 0 draws no noise, so ``generator`` goes unused."""
        sa, sb, sa_prev, sb_prev = self._coefficients[i]
        if self.prediction_type == "epsilon":
            x0, eps = (x - sb * model_output) / sa, model_output
        elif self.prediction_type == "sample":
            x0, eps = model_output, (x - sa * model_output) / sb
        else:  # v_prediction
            x0, eps = sa * x - sb * model_output, sa * model_output + sb * x
        if self.clip is not None:
            x0 = x0.clamp(-self.clip, self.clip)
        return sa_prev * x0 + sb_prev * eps
