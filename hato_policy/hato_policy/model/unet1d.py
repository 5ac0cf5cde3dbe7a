"""The 1-D temporal U-Net of diffusion policy's CNN model, conditioned by FiLM.

The condition is the diffusion-step embedding concatenated with the observation features; each
residual block turns it (Mish -> Linear) into a per-channel scale and bias for its first conv.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from hato_policy.model.conv1d import Conv1dBlock, Downsample1d, Upsample1d
from hato_policy.model.positional_embedding import SinusoidalPosEmb


class ConditionalResidualBlock1D(nn.Module):
    def __init__(self, in_ch: int, out_ch: int, cond_dim: int, kernel_size: int,
                 n_groups: int) -> None:
        super().__init__()
        self.out_ch = out_ch
        self.conv1 = Conv1dBlock(in_ch, out_ch, kernel_size, n_groups)
        self.conv2 = Conv1dBlock(out_ch, out_ch, kernel_size, n_groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * out_ch))
        self.residual = nn.Conv1d(in_ch, out_ch, 1) if in_ch != out_ch else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """x: (B, in_ch, T), cond: (B, cond_dim) -> (B, out_ch, T)"""
        scale, bias = self.film(cond).unsqueeze(-1).chunk(2, dim=1)
        y = self.conv1(x) * scale + bias
        return self.conv2(y) + self.residual(x)


class ConditionalUnet1D(nn.Module):
    def __init__(self, action_dim: int, cond_dim: int, dims: Sequence[int] = (256, 512, 1024),
                 kernel_size: int = 5, n_groups: int = 8, step_embed_dim: int = 128,
                 in_dim: int | None = None) -> None:
        """``in_dim``: input channels per step when more than the action (the committed-row
        mask of a prefix-conditioned policy); the output is always ``action_dim``."""
        super().__init__()
        self.in_dim = action_dim if in_dim is None else int(in_dim)
        self.step_encoder = nn.Sequential(
            SinusoidalPosEmb(step_embed_dim), nn.Linear(step_embed_dim, 4 * step_embed_dim),
            nn.Mish(), nn.Linear(4 * step_embed_dim, step_embed_dim))
        c = step_embed_dim + cond_dim
        chans = [self.in_dim, *dims]
        pairs = list(zip(chans[:-1], chans[1:], strict=True))

        def block(i: int, o: int) -> ConditionalResidualBlock1D:
            return ConditionalResidualBlock1D(i, o, c, kernel_size, n_groups)

        self.down = nn.ModuleList()
        for k, (i, o) in enumerate(pairs):
            last = k == len(pairs) - 1
            self.down.append(nn.ModuleList([block(i, o), block(o, o),
                                            nn.Identity() if last else Downsample1d(o)]))
        self.mid = nn.ModuleList([block(dims[-1], dims[-1]), block(dims[-1], dims[-1])])
        self.up = nn.ModuleList()
        for i, o in reversed(pairs[1:]):  # every up level undoes one down-sampling
            self.up.append(nn.ModuleList([block(2 * o, i), block(i, i), Upsample1d(i)]))
        self.final = nn.Sequential(Conv1dBlock(dims[0], dims[0], kernel_size, n_groups),
                                   nn.Conv1d(dims[0], action_dim, 1))

    def forward(self, x: torch.Tensor, timestep: torch.Tensor, global_cond: torch.Tensor
                ) -> torch.Tensor:
        """x: (B, T, in_dim), timestep: (B,), global_cond: (B, cond_dim) -> (B, T, action_dim)"""
        cond = torch.cat([self.step_encoder(timestep), global_cond], dim=-1)
        h = x.transpose(1, 2)
        skips = []  # the finest level's output feeds no up level
        for res1, res2, down in self.down:
            h = res2(res1(h, cond), cond)
            skips.append(h)
            h = down(h)
        skips = skips[1:]
        for res in self.mid:
            h = res(h, cond)
        for res1, res2, up in self.up:
            h = torch.cat([h, skips.pop()], dim=1)
            h = up(res2(res1(h, cond), cond))
        return self.final(h).transpose(1, 2)
