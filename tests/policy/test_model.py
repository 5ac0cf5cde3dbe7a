"""Network pieces: shapes for every modality set, GroupNorm everywhere, scheduler, EMA, config."""

from __future__ import annotations

import pytest
import torch
from hato_policy.config import MODALITIES, PolicyConfig, load_config
from hato_policy.ema import EMA, ema_decay
from hato_policy.model.encoders import ObservationEncoder, crop
from hato_policy.model.policy import DiffusionPolicy
from hato_policy.model.resnet import ResNet18
from hato_policy.model.unet1d import ConditionalUnet1D

from hato import rig

from .conftest import tiny_config

DIMS = {"eef_pose": 12, "hand_joints": 12, "touch": 60}


def fake_obs(cfg: PolicyConfig, b: int = 3) -> dict[str, torch.Tensor]:
    h, w = cfg.model.image_size
    t = cfg.model.obs_horizon
    obs = {}
    for f in cfg.model.obs_fields():
        if f.startswith("rgb_"):
            obs[f] = torch.randint(0, 256, (b, t, 3, h, w), dtype=torch.uint8)
        elif f.startswith("depth_"):
            obs[f] = torch.rand(b, t, 1, h, w) * 3000
        else:
            obs[f] = torch.rand(b, t, DIMS[f]) * 2 - 1
    return obs


@pytest.mark.parametrize("modality", sorted(MODALITIES))
def test_shapes_through_every_piece_for_each_modality(modality):
    cfg = tiny_config(f"model.modality={modality}")
    policy = DiffusionPolicy(cfg, DIMS)
    lowdim, cams, depth = MODALITIES[modality]
    assert set(policy.encoder.mlps) == set(lowdim)
    assert set(policy.encoder.resnets) == set(cams)
    for cam in cams:
        assert policy.encoder.resnets[cam].stem[0].in_channels == (4 if depth else 3)
    obs = fake_obs(cfg)
    feats = policy.encoder(obs)
    assert feats.shape == (3, 16 * len(lowdim) + 8 * len(cams))
    for f in lowdim:
        assert policy.encoder.mlps[f](obs[f][:, 0]).shape == (3, 16)
    for cam in cams:
        img = torch.rand(3, 4 if depth else 3, *cfg.model.crop_size)
        assert policy.encoder.resnets[cam](img).shape == (3, 8)
    x = torch.randn(3, 16, rig.ACTION_DIM)
    assert policy.unet(x, torch.tensor([0, 50, 99]), feats).shape == x.shape
    loss = policy({"obs": obs, "action": x})
    assert loss.ndim == 0 and torch.isfinite(loss)
    loss.backward()
    assert all(p.grad is not None for p in policy.parameters())
    policy.eval()
    assert policy.sample(obs).shape == (3, 16, rig.ACTION_DIM)


def test_unet_channel_sizes_come_from_config():
    net = ConditionalUnet1D(24, 10, dims=(8, 16, 32), kernel_size=3, n_groups=4,
                            step_embed_dim=8)
    convs = [m for m in net.modules() if isinstance(m, torch.nn.Conv1d)]
    assert max(c.out_channels for c in convs) == 32
    assert {c.kernel_size[0] for c in convs} >= {3}
    out = net(torch.randn(2, 16, 24), torch.tensor([1, 2]), torch.randn(2, 10))
    assert out.shape == (2, 16, 24)
    with pytest.raises(ValueError, match="divisible"):
        load_config("cpu-small", overrides=["model.horizon=10", "model.unet.dims=[8,16,32]"])


def test_groupnorm_replaces_every_batchnorm_in_the_paper_model():
    cfg = load_config("paper", overrides=["model.modality=depth"])
    policy = DiffusionPolicy(cfg, DIMS)
    kinds = {type(m) for m in policy.modules()}
    assert not any(issubclass(k, torch.nn.modules.batchnorm._BatchNorm) for k in kinds)
    norms = [m for m in policy.encoder.resnets["head"].modules()
             if isinstance(m, torch.nn.GroupNorm)]
    assert len(norms) == 1 + 2 * 8 + 3  # stem, two per basic block, three projections
    assert all(n.num_groups == n.num_channels // 16 for n in norms)
    r = policy.encoder.resnets["head"]
    assert r.fc.out_features == 32 and r.stem[0].in_channels == 4
    # ResNet-18's stage widths at the original scale.
    widths = [s[0].conv1.out_channels for s in r.stages]
    assert widths == [64, 128, 256, 512]
    assert sum(p.numel() for p in ResNet18(3, 64, 1000).parameters()) == pytest.approx(
        11.69e6, rel=0.01)  # the published ResNet-18 size (GroupNorm has BatchNorm's params)


def test_schedulers_have_100_training_steps_and_each_presets_sampling():
    """The paper's 15 DDPM steps; cpu-small's 4 DDIM steps (a clean-sample model). Both start
    from pure noise at t = 99."""
    for preset, kind, steps in (("paper", "DDPMScheduler", 15), ("cpu-small", "DDIMScheduler", 4)):
        policy = DiffusionPolicy(tiny_config(preset=preset), DIMS)
        assert policy.noise_scheduler.config.num_train_timesteps == 100
        assert policy.noise_scheduler.config.beta_schedule == "squaredcos_cap_v2"
        assert type(policy.sample_scheduler).__name__ == kind
        ts = policy.sample_scheduler.timesteps.tolist()
        assert len(ts) == steps and ts[0] == 99 and ts == sorted(ts, reverse=True)
    assert load_config("paper").diffusion.prediction_type == "epsilon"


def test_crop_random_in_training_centre_in_eval():
    img = torch.arange(2 * 10 * 12, dtype=torch.float32).reshape(2, 1, 10, 12)
    c = crop(img, (8, 10), random=False)
    assert torch.equal(c, img[:, :, 1:9, 1:11])
    torch.manual_seed(0)
    seen = {tuple(crop(img, (8, 10), random=True)[:, 0, 0, 0].tolist()) for _ in range(20)}
    assert len(seen) > 1
    enc = ObservationEncoder({}, ["head"], False, (8, 10), resnet_width=4, image_feature_dim=8)
    enc.eval()
    x = {"rgb_head": torch.randint(0, 256, (2, 1, 3, 10, 12), dtype=torch.uint8)}
    assert torch.equal(enc(x), enc(x))


def test_ema_follows_the_decay_formula():
    assert ema_decay(0) == 0.0
    assert ema_decay(10, power=0.75) == pytest.approx(1 - 11 ** -0.75)
    assert ema_decay(10**9) == 0.9999
    net = torch.nn.Linear(2, 1, bias=False)
    ema = EMA(net, power=0.75, max_decay=0.9999)
    with torch.no_grad():
        net.weight.fill_(1.0)
    ema.update(net)  # decay 0: a copy
    assert torch.equal(ema.model.weight, net.weight)
    with torch.no_grad():
        net.weight.fill_(3.0)
    d = ema.update(net)
    assert d == pytest.approx(1 - 2 ** -0.75)
    assert torch.allclose(ema.model.weight, torch.full((1, 2), d * 1.0 + (1 - d) * 3.0))
    assert not ema.model.weight.requires_grad


def test_config_overrides_and_errors(tmp_path):
    cfg = load_config("cpu-small", overrides=["model.unet.dims=[64,128,256]",
                                              "train.lr=3e-4", "model.modality=no_touch"])
    assert cfg.model.unet.dims == [64, 128, 256] and cfg.train.lr == 3e-4
    assert cfg.model.obs_fields() == ["eef_pose", "hand_joints", "rgb_left_wrist",
                                      "rgb_right_wrist", "rgb_head"]
    assert PolicyConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="model.unet.dimz"):
        load_config("cpu-small", overrides=["model.unet.dimz=[1]"])
    with pytest.raises(ValueError, match="model.modality"):
        load_config("cpu-small", overrides=["model.modality=smell"])
    with pytest.raises(ValueError, match="train.batch_size"):
        load_config("cpu-small", overrides=["train.batch_size=big"])
    with pytest.raises(ValueError, match="unknown preset"):
        load_config("gpu-huge")
    f = tmp_path / "c.yaml"
    f.write_text("model: {modality: depth}\n")
    assert load_config(path=f).model.use_depth
    paper = load_config("paper")
    assert paper.model.image_size == [240, 320] and paper.model.crop_size == (216, 288)
    assert paper.train.lr == 1e-4 and paper.train.batch_size == 128
    assert paper.train.warmup_steps == 500 and paper.model.unet.dims == [256, 512, 1024]
