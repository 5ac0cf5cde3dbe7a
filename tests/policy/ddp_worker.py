"""One torchrun process of the DDP test: train a tiny model, dump what the test compares."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import torch

torch.set_num_threads(1)

from hato_policy.config import load_config  # noqa: E402
from hato_policy.train import run_training  # noqa: E402
from safetensors.torch import save_file  # noqa: E402


def main() -> None:
    dataset, base, overrides = sys.argv[1], Path(sys.argv[2]), json.loads(sys.argv[3])
    rank = int(os.environ["RANK"])
    cfg = load_config("cpu-small", overrides=overrides)
    # Each rank gets its own output folder here, so the test can see which ranks wrote.
    run = run_training(cfg, dataset, base / f"out{rank}", max_steps=4, progress=False,
                       log=lambda s: None)
    save_file({k: v.contiguous() for k, v in run.policy.state_dict().items()},
              base / f"policy{rank}.safetensors")
    save_file({k: v.contiguous() for k, v in run.ema.model.state_dict().items()},
              base / f"ema{rank}.safetensors")
    run.sampler.set_epoch(0)
    (base / f"info{rank}.json").write_text(json.dumps({
        "world": run.dist.world, "indices": list(run.sampler),
        "batch": run.loader.batch_size, "step": run.step}))
    torch.distributed.destroy_process_group()


if __name__ == "__main__":
    main()
