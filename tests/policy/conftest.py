"""Shared policy fixtures: a dataset with a known observation->action mapping, tiny configs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hato import rig
from hato.data import synthetic

# Two cores shared with other work: one intra-op thread avoids oversubscription stalls.
torch.set_num_threads(1)

TINY = [  # the paper's 16-action chunks: the tests' hand-computed shapes
    "model.horizon=16", "model.image_size=[24,32]", "model.resnet.width=4", "model.resnet.feature_dim=8",
    "model.mlp_hidden=32", "model.mlp_out=16", "model.unet.dims=[16,32]",
    "model.unet.step_embed_dim=16", "train.batch_size=16", "train.warmup_steps=5",
    "train.eval_every=1000", "train.eval_samples=32", "train.num_workers=0",
    "train.log_every=5", "train.checkpoint_every=100000",
]


def tiny_config(*extra: str, preset: str = "cpu-small"):
    from hato_policy.config import load_config

    return load_config(preset, overrides=[*TINY, *extra])


@pytest.fixture(scope="session")
def mapped_dataset(tmp_path_factory):
    return synthetic.write_mapped_dataset(tmp_path_factory.mktemp("mapped") / "ds",
                                          episodes=16, steps=30, image_size=(24, 32))


@pytest.fixture(scope="session")
def tiny_checkpoint(mapped_dataset, tmp_path_factory):
    from hato_policy.train import train

    out = tmp_path_factory.mktemp("run")
    return train(tiny_config(), mapped_dataset, out, max_steps=10, progress=False,
                 log=lambda s: None)


def measured() -> np.ndarray:
    """The rig at its reset pose in the action's layout (arms rad, hands 0.2 of their range)."""
    sl = rig.action_slices()
    a = np.zeros(rig.ACTION_DIM)
    for s in rig.SIDES:
        a[sl[f"{s}_arm"]] = rig.arm_reset_rad(s)
        a[sl[f"{s}_hand"]] = 0.2
    return a
