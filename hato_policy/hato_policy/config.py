"""Every choice of the policy in one validated dataclass tree; presets are YAML files of it.

``load_config(preset, path, overrides)`` reads ``presets/<preset>.yaml`` (or ``path``), applies
dotted overrides such as ``"model.unet.dims=[16,32]"`` (values parsed as YAML) and validates the
result, naming the bad field. Modality sets are the paper's ablations (see :data:`MODALITIES`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from hato import rig

PRESET_DIR = Path(__file__).resolve().parent / "presets"
LOWDIM_INPUTS = ("eef_pose", "hand_joints", "touch")
# modality -> (low-dimensional inputs, cameras ("all" = every camera of the rig), depth as a
# fourth image channel). "eef_only" is proprioception alone: neither vision nor touch.
MODALITIES: dict[str, tuple[tuple[str, ...], tuple[str, ...], bool]] = {
    "all": (LOWDIM_INPUTS, rig.CAMERAS, False),
    "no_touch": (("eef_pose", "hand_joints"), rig.CAMERAS, False),
    "no_vision": (LOWDIM_INPUTS, (), False),
    "eef_only": (("eef_pose", "hand_joints"), (), False),
    "depth": (LOWDIM_INPUTS, rig.CAMERAS, True),
    "wrist_only": (LOWDIM_INPUTS, ("left_wrist", "right_wrist"), False),
    "third_view_only": (LOWDIM_INPUTS, ("head",), False),
}
# Denoising samplers: "ddpm" (stochastic, the paper's) or "ddim" (deterministic, eta 0), which
# keeps a clean-sample model's chunks with a few steps.
SAMPLERS = ("ddpm", "ddim")
# Inference backends: torch, ONNX Runtime for the encoder and U-Net on a CPU, or auto (onnx
# where it works, else torch).
BACKENDS = ("torch", "onnx", "auto")


@dataclass
class ResNetConfig:
    width: int = 64  # channels of the first stage (ResNet-18: 64, stages 64/128/256/512)
    feature_dim: int = 32  # fc output per camera


@dataclass
class UNetConfig:
    dims: list[int] = field(default_factory=lambda: [256, 512, 1024])
    kernel_size: int = 5
    n_groups: int = 8
    step_embed_dim: int = 128


@dataclass
class ModelConfig:
    modality: str = "all"
    horizon: int = 16
    obs_horizon: int = 1
    action_dim: int = rig.ACTION_DIM
    image_size: list[int] = field(default_factory=lambda: [240, 320])  # network input (H, W)
    crop_fraction: float = 0.9  # random crop in training, centre crop in evaluation
    mlp_hidden: int = 256
    mlp_out: int = 64
    resnet: ResNetConfig = field(default_factory=ResNetConfig)
    unet: UNetConfig = field(default_factory=UNetConfig)
    # Committed-prefix conditioning: in training, the first 1..prefix_steps rows of each chunk
    # (none for half the samples) are given clean, with a mask channel, and only the rest is
    # learned, so the network learns to continue a plan already under way; deployed with
    # ``inpaint``, each chunk continues the steps committed while it was computed. 0: off (the
    # paper's policy, replacement inpainting).
    prefix_steps: int = 0

    @property
    def crop_size(self) -> tuple[int, int]:
        h, w = self.image_size
        return max(1, round(h * self.crop_fraction)), max(1, round(w * self.crop_fraction))

    @property
    def lowdim_inputs(self) -> tuple[str, ...]:
        return MODALITIES[self.modality][0]

    @property
    def cameras(self) -> tuple[str, ...]:
        return MODALITIES[self.modality][1]

    @property
    def use_depth(self) -> bool:
        return MODALITIES[self.modality][2]

    def obs_fields(self) -> list[str]:
        """Dataset fields this model reads, in a fixed order."""
        out = list(self.lowdim_inputs) + [f"rgb_{c}" for c in self.cameras]
        if self.use_depth:
            out += [f"depth_{c}" for c in self.cameras]
        return out


@dataclass
class DiffusionConfig:
    train_steps: int = 100
    inference_steps: int = 15
    beta_schedule: str = "squaredcos_cap_v2"
    prediction_type: str = "epsilon"
    clip_sample: bool = True
    # "trailing" starts the 15 inference steps at t=99 (pure noise); diffusers' default
    # "leading" would start at t=84.
    timestep_spacing: str = "trailing"
    sampler: str = "ddpm"  # one of SAMPLERS; older checkpoints have none and were DDPM


def check_sampling(sampler: str, steps: int, train_steps: int) -> None:
    """A clear error for a sampler or step count the model cannot sample with."""
    if sampler not in SAMPLERS:
        raise ValueError(f"diffusion.sampler must be one of {list(SAMPLERS)}, got {sampler!r}")
    if isinstance(steps, bool) or not isinstance(steps, int) or not 1 <= steps <= train_steps:
        raise ValueError(f"diffusion.inference_steps must be an integer in 1..{train_steps} "
                         f"(the training steps), got {steps!r}")


@dataclass
class TrainConfig:
    batch_size: int = 128
    lr: float = 1e-4
    weight_decay: float = 1e-5
    betas: list[float] = field(default_factory=lambda: [0.95, 0.999])
    warmup_steps: int = 500
    max_steps: int = 200_000  # the cosine schedule's length unless a time budget sets it
    eval_every: int = 1000  # steps between held-out ActionMSE evaluations
    eval_samples: int = 256  # held-out samples per evaluation (evenly spaced)
    checkpoint_every: int = 5000
    log_every: int = 10
    ema_power: float = 0.75
    ema_max: float = 0.9999
    num_workers: int = 2
    seed: int = 0


@dataclass
class PolicyConfig:
    model: ModelConfig = field(default_factory=ModelConfig)
    diffusion: DiffusionConfig = field(default_factory=DiffusionConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    preset: str = ""

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        m, d, t = self.model, self.diffusion, self.train
        if m.modality not in MODALITIES:
            raise ValueError(f"model.modality must be one of {sorted(MODALITIES)}, "
                             f"got {m.modality!r}")
        levels = len(m.unet.dims)
        if levels < 1 or any(int(c) <= 0 for c in m.unet.dims):
            raise ValueError(f"model.unet.dims must be positive channel counts, got {m.unet.dims}")
        if m.horizon < 1 or m.horizon % (2 ** (levels - 1)):
            raise ValueError(f"model.horizon {m.horizon} must be divisible by 2**(levels-1) = "
                             f"{2 ** (levels - 1)} for model.unet.dims {m.unet.dims}")
        if any(int(c) % m.unet.n_groups for c in m.unet.dims):
            raise ValueError(f"model.unet.dims {m.unet.dims} must be multiples of "
                             f"model.unet.n_groups {m.unet.n_groups}")
        if m.unet.kernel_size < 1 or m.unet.kernel_size % 2 == 0:
            raise ValueError(f"model.unet.kernel_size must be odd, got {m.unet.kernel_size}")
        if len(m.image_size) != 2 or min(m.image_size) < 16:
            raise ValueError(f"model.image_size must be [H, W] >= 16, got {m.image_size}")
        if not 0.1 <= m.crop_fraction <= 1.0:
            raise ValueError(f"model.crop_fraction must be in [0.1, 1], got {m.crop_fraction}")
        if m.resnet.width < 1 or m.resnet.feature_dim < 1:
            raise ValueError("model.resnet.width and model.resnet.feature_dim must be positive")
        if m.obs_horizon < 1:
            raise ValueError("model.obs_horizon must be >= 1")
        if isinstance(m.prefix_steps, bool) or not 0 <= m.prefix_steps < m.horizon:
            raise ValueError(f"model.prefix_steps must be in 0..{m.horizon - 1} (below "
                             f"model.horizon), got {m.prefix_steps!r}")
        if d.train_steps < 1:
            raise ValueError(f"diffusion.train_steps must be positive, got {d.train_steps}")
        check_sampling(d.sampler, d.inference_steps, d.train_steps)
        if d.prediction_type not in ("epsilon", "sample"):
            raise ValueError("diffusion.prediction_type must be 'epsilon' or 'sample'")
        if t.batch_size < 1 or t.lr <= 0 or t.max_steps < 1 or t.eval_every < 1:
            raise ValueError("train.batch_size, train.lr, train.max_steps and train.eval_every "
                             "must be positive")
        if not 0.0 < t.ema_max < 1.0 or t.ema_power <= 0:
            raise ValueError("train.ema_max must be in (0, 1) and train.ema_power positive")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PolicyConfig:
        return _build(cls, data, "")


def _build(cls: type, data: Mapping[str, Any], prefix: str) -> Any:
    if not isinstance(data, Mapping):
        raise ValueError(f"{prefix.rstrip('.') or 'config'}: expected a mapping, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ValueError(f"unknown config field(s) {[prefix + u for u in unknown]}; "
                         f"{prefix.rstrip('.') or 'config'} has {sorted(fields)}")
    kwargs = {}
    for name, value in data.items():
        f = fields[name]
        sub = _dataclass_of(f)
        if sub is not None:
            kwargs[name] = _build(sub, value, f"{prefix}{name}.")
        else:
            kwargs[name] = _coerce(f, value, prefix + name)
    return cls(**kwargs)


def _dataclass_of(f: dataclasses.Field) -> type | None:
    default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
    return type(default) if dataclasses.is_dataclass(default) else None


def _coerce(f: dataclasses.Field, value: Any, name: str) -> Any:
    default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
    kind = type(default)
    if kind is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{name}: expected true/false, got {value!r}")
        return value
    if kind in (int, float):
        if isinstance(value, str):  # YAML 1.1 reads "3e-4" as a string
            try:
                value = float(value)
            except ValueError:
                pass
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{name}: expected a number, got {value!r}")
        if kind is int and float(value) != int(value):
            raise ValueError(f"{name}: expected an integer, got {value!r}")
        return kind(value)
    if kind is list:
        if not isinstance(value, list | tuple):
            raise ValueError(f"{name}: expected a list, got {value!r}")
        item = type(default[0]) if default else float
        try:
            return [item(v) for v in value]
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: expected a list of {item.__name__}, got {value!r}") from exc
    if kind is str:
        if not isinstance(value, str):
            raise ValueError(f"{name}: expected a string, got {value!r}")
        return value
    return value


def presets() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.yaml"))


def apply_overrides(data: dict[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    """Set ``"a.b.c=value"`` entries (value parsed as YAML) in a nested dict."""
    for item in overrides:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"override {item!r} is not key=value (e.g. model.unet.dims=[16,32])")
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError as exc:
            raise ValueError(f"override {item!r}: value is not valid YAML ({exc})") from exc
        node = data
        parts = key.strip().split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ValueError(f"override {item!r}: {p} is not a group of fields")
        node[parts[-1]] = value
    return data


def load_config(preset: str | None = "cpu-small", path: str | Path | None = None,
                overrides: Iterable[str] = ()) -> PolicyConfig:
    """A preset (or a YAML file, which wins over the preset) with dotted overrides applied."""
    if path is not None:
        source = Path(path)
        name = source.stem
    else:
        source = PRESET_DIR / f"{preset}.yaml"
        name = str(preset)
        if not source.is_file():
            raise ValueError(f"unknown preset {preset!r}; choose from {presets()}")
    data = yaml.safe_load(source.read_text()) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{source}: expected a mapping of config groups")
    data.setdefault("preset", name)
    return PolicyConfig.from_dict(apply_overrides(data, overrides))
