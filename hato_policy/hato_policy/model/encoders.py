"""Observation encoder: one MLP per low-dimensional input, one ResNet-18 per camera, concatenated.

Inputs arrive as the dataset gives them, with a batch and an observation-time axis:
low-dimensional fields normalised (B, To, D); ``rgb_<cam>`` raw uint8 (B, To, 3, H, W);
``depth_<cam>`` millimetres (B, To, 1, H, W). Images keep their raw units in the data (the
paper's convention) and are scaled here by fixed constants: RGB by 1/255, depth to metres.
Crops: random while training (a different window per sample), centred in evaluation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import nn

from hato_policy.model.mlp import MLP
from hato_policy.model.resnet import ResNet18

DEPTH_SCALE = 1e-3  # millimetres -> metres


def crop(images: torch.Tensor, size: tuple[int, int], random: bool) -> torch.Tensor:
    """images: (N, C, H, W) -> (N, C, h, w); a random window per image, or the centre one."""
    n, _, h_in, w_in = images.shape
    h, w = size
    if (h, w) == (h_in, w_in):
        return images
    if not random:
        top, left = (h_in - h) // 2, (w_in - w) // 2
        return images[:, :, top:top + h, left:left + w]
    tops = torch.randint(0, h_in - h + 1, (n,)).tolist()
    lefts = torch.randint(0, w_in - w + 1, (n,)).tolist()
    return torch.stack([images[i, :, t:t + h, s:s + w]
                        for i, (t, s) in enumerate(zip(tops, lefts, strict=True))])


class ObservationEncoder(nn.Module):
    def __init__(self, lowdim: Mapping[str, int], cameras: Sequence[str], use_depth: bool,
                 crop_size: tuple[int, int], mlp_hidden: int = 256, mlp_out: int = 64,
                 resnet_width: int = 64, image_feature_dim: int = 32) -> None:
        super().__init__()
        self.lowdim_fields = list(lowdim)
        self.cameras = list(cameras)
        self.use_depth = use_depth
        self.crop_size = tuple(crop_size)
        self.mlps = nn.ModuleDict({f: MLP(d, mlp_hidden, mlp_out) for f, d in lowdim.items()})
        channels = 4 if use_depth else 3
        self.resnets = nn.ModuleDict({c: ResNet18(channels, resnet_width, image_feature_dim)
                                      for c in self.cameras})
        self.feature_dim = mlp_out * len(self.mlps) + image_feature_dim * len(self.resnets)

    def forward(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """obs: {field: (B, To, ...)} -> (B, To * feature_dim)"""
        first = obs[self.lowdim_fields[0] if self.lowdim_fields else f"rgb_{self.cameras[0]}"]
        b, t = first.shape[:2]
        feats = [self.mlps[f](obs[f].reshape(b * t, -1).float()) for f in self.lowdim_fields]
        for cam in self.cameras:
            img = obs[f"rgb_{cam}"].reshape(b * t, *obs[f"rgb_{cam}"].shape[2:]).float() / 255.0
            if self.use_depth:
                d = obs[f"depth_{cam}"]
                img = torch.cat([img, d.reshape(b * t, *d.shape[2:]).float() * DEPTH_SCALE], 1)
            feats.append(self.resnets[cam](crop(img, self.crop_size, self.training)))
        return torch.cat(feats, dim=-1).reshape(b, -1)
