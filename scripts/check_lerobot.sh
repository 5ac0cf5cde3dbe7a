#!/usr/bin/env bash
# Check a hato LeRobot export with LeRobot itself: load it with LeRobotDataset, read every
# frame, and train LeRobot's diffusion policy for a few steps on it.
#
#   scripts/check_lerobot.sh [EXPORT_DIR]
#
# Without EXPORT_DIR a small export is made first (synthetic episode bags -> hato dataset ->
# `hato dataset export --format lerobot`) with the project's own virtualenv.
# LeRobot gets a virtualenv of its own (pip install lerobot==0.4.4: torch and its CUDA wheels,
# about 3 GB), in $LEROBOT_VENV (default build/lerobot-venv), which is why this is not part of
# `make test`. Environment: LEROBOT_VENV, PYTHON (interpreter for that venv, default python3),
# HATO_PYTHON (default .venv/bin/python), LEROBOT_VIDEO_BACKEND (default: torchcodec when it
# loads, else pyav), STEPS (training steps, default 5).
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${LEROBOT_VENV:-$REPO/build/lerobot-venv}"
PYTHON="${PYTHON:-python3}"
HATO_PYTHON="${HATO_PYTHON:-$REPO/.venv/bin/python}"
STEPS="${STEPS:-5}"
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT

if [ "$#" -ge 1 ]; then
    EXPORT="$(cd "$1" && pwd)"
else
    EXPORT="$WORK/lerobot"
    echo "== making a small export in $EXPORT"
    "$HATO_PYTHON" - "$WORK" <<'PY'
import sys
from pathlib import Path

from hato.data import synthetic
from hato.data.build import BuildConfig, build_dataset
from hato.data.lerobot import ExportConfig, export_lerobot
from hato.data.typestore import get_typestore

work = Path(sys.argv[1])
ts = get_typestore()
bags = []
for i in range(3):
    bags.append(work / "bags" / f"ep{i}")
    synthetic.write_episode(bags[-1], ts, synthetic.SynthSpec(
        duration_s=4.0, image_shape=(96, 128), offset=0.01 * i, seed=i))
build_dataset(bags, work / "dataset", BuildConfig(image_size=(96, 128), engaged="all"),
              progress=False)
print(export_lerobot(work / "dataset", work / "lerobot", ExportConfig(progress=False)))
PY
fi

if [ ! -x "$VENV/bin/python" ]; then
    echo "== creating $VENV"
    "$PYTHON" -m venv "$VENV"
fi
echo "== pip install lerobot==0.4.4 into $VENV"
"$VENV/bin/python" -m pip install -q --disable-pip-version-check "lerobot==0.4.4"
"$VENV/bin/python" -c "import lerobot, torch; print('lerobot', lerobot.__version__, 'torch', torch.__version__)"

echo "== loading $EXPORT with LeRobotDataset and training diffusion for $STEPS steps"
"$VENV/bin/python" - "$EXPORT" "$STEPS" <<'PY'
import os
import sys
import time

import torch
from lerobot.configs.types import FeatureType
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.utils import dataset_to_policy_features
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy
from lerobot.policies.factory import make_pre_post_processors

root, steps = sys.argv[1], int(sys.argv[2])


def pick_backend() -> str:
    if os.environ.get("LEROBOT_VIDEO_BACKEND"):
        return os.environ["LEROBOT_VIDEO_BACKEND"]
    try:
        from torchcodec.decoders import VideoDecoder  # noqa: F401 - needs FFmpeg libraries
        return "torchcodec"
    except Exception as e:  # noqa: BLE001
        print(f"torchcodec unusable ({type(e).__name__}), using pyav")
        return "pyav"


backend = pick_backend()
ds = LeRobotDataset("hato/export", root=root, video_backend=backend)
print(f"loaded: {ds.meta.total_episodes} episodes, {len(ds)} frames, fps {ds.fps}, "
      f"cameras {ds.meta.camera_keys}, video backend {backend}")
t0 = time.monotonic()
for i in range(len(ds)):
    item = ds[i]
print(f"read every frame in {time.monotonic() - t0:.1f} s; last frame:")
for k, v in item.items():
    if isinstance(v, torch.Tensor):
        print(f"  {k}: {tuple(v.shape)} {v.dtype}")
    else:
        print(f"  {k}: {v!r}")

features = dataset_to_policy_features(ds.meta.features)
outputs = {k: f for k, f in features.items() if f.type is FeatureType.ACTION}
inputs = {k: f for k, f in features.items()
          if k == "observation.state" or k.startswith("observation.images.")}
cfg = DiffusionConfig(input_features=inputs, output_features=outputs, n_obs_steps=2,
                      horizon=16, n_action_steps=8, crop_shape=None, down_dims=(64, 128, 256),
                      num_inference_steps=10, device="cuda" if torch.cuda.is_available() else "cpu")
train = LeRobotDataset("hato/export", root=root, video_backend=backend,
                       delta_timestamps=resolve_delta_timestamps(cfg, ds.meta))
policy = DiffusionPolicy(cfg).to(cfg.device)
pre, _ = make_pre_post_processors(cfg, dataset_stats=ds.meta.stats)
loader = torch.utils.data.DataLoader(train, batch_size=8, shuffle=True, num_workers=0)
opt = torch.optim.Adam(policy.parameters(), lr=1e-4)
policy.train()
done = 0
while done < steps:
    for batch in loader:
        loss, _ = policy.forward(pre(batch))
        opt.zero_grad()
        loss.backward()
        opt.step()
        done += 1
        print(f"diffusion step {done}: loss {loss.item():.4f}")
        if done == steps:
            break
print("check_lerobot: OK")
PY
