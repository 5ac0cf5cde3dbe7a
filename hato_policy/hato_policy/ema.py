"""Exponential moving average of the weights, used for evaluation and deployment.

diffusion_policy's schedule: decay = 1 - (1 + step / inv_gamma) ** -power, clamped to
[0, max_decay], so the average starts as a copy of the weights and slows down as training goes.
"""

from __future__ import annotations

import copy

import torch
from torch import nn


def ema_decay(step: int, power: float = 0.75, max_decay: float = 0.9999,
              inv_gamma: float = 1.0) -> float:
    value = 1.0 - (1.0 + step / inv_gamma) ** -power
    return float(min(max(value, 0.0), max_decay))


class EMA:
    def __init__(self, model: nn.Module, power: float = 0.75, max_decay: float = 0.9999) -> None:
        self.model = copy.deepcopy(model).eval()
        self.model.requires_grad_(False)
        self.power, self.max_decay = power, max_decay
        self.step = 0

    @torch.no_grad()
    def update(self, model: nn.Module) -> float:
        """Blend ``model``'s current weights in; returns the decay used."""
        decay = ema_decay(self.step, self.power, self.max_decay)
        for avg, p in zip(self.model.parameters(), model.parameters(), strict=True):
            avg.mul_(decay).add_(p.detach(), alpha=1.0 - decay)
        for avg, b in zip(self.model.buffers(), model.buffers(), strict=True):
            avg.copy_(b)
        self.step += 1
        return decay
