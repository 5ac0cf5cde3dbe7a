"""DistributedDataParallel: two gloo processes on the CPU, launched by torchrun."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import torch
from safetensors.torch import load_file

from .conftest import TINY

HERE = Path(__file__).resolve().parent


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["OMP_NUM_THREADS"] = "1"
    for k in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT"):
        env.pop(k, None)
    return env


def test_two_gloo_processes_train_identically_and_only_rank0_writes(mapped_dataset, tmp_path):
    overrides = [*TINY, "train.batch_size=8"]
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           str(HERE / "ddp_worker.py"), str(mapped_dataset), str(tmp_path), json.dumps(overrides)]
    res = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stderr[-3000:]
    p0, p1 = load_file(tmp_path / "policy0.safetensors"), load_file(tmp_path / "policy1.safetensors")
    e0, e1 = load_file(tmp_path / "ema0.safetensors"), load_file(tmp_path / "ema1.safetensors")
    assert p0.keys() == p1.keys()
    for k in p0:
        assert torch.equal(p0[k], p1[k]), k
        assert torch.equal(e0[k], e1[k]), k
    # Training changed the weights (the ranks agree on trained weights, not just the init).
    ck = load_file(tmp_path / "out0" / "checkpoint" / "train_state.safetensors")
    assert all(torch.equal(ck[f"model.{k}"], p0[k]) for k in p0)
    info = [json.loads((tmp_path / f"info{r}.json").read_text()) for r in (0, 1)]
    assert info[0]["world"] == info[1]["world"] == 2
    assert info[0]["batch"] == info[1]["batch"] == 4  # the global batch of 8, split in two
    assert info[0]["step"] == info[1]["step"] == 4
    assert set(info[0]["indices"]).isdisjoint(info[1]["indices"])  # DistributedSampler shards
    # Only rank 0 wrote: rank 1's folder was never created.
    assert (tmp_path / "out0" / "checkpoint" / "model.safetensors").is_file()
    assert (tmp_path / "out0" / "curves.png").is_file()
    assert not (tmp_path / "out1").exists()


def test_hato_train_nproc_launches_torchrun(mapped_dataset, tmp_path):
    sets = []
    for s in [*TINY, "train.batch_size=8"]:
        sets += ["--set", s]
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "hato.cli.main", "train", "--dataset", str(mapped_dataset),
           "--out", str(out), "--nproc", "2", "--max-steps", "2", "--no-progress", *sets]
    res = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stderr[-3000:]
    lines = [json.loads(x) for x in res.stdout.splitlines() if x.startswith("{")]
    assert len(lines) == 1 and lines[0]["step"] == 2  # one report: rank 0's
    assert "2 process(es)" in res.stderr
    assert (out / "checkpoint" / "model.safetensors").is_file()
