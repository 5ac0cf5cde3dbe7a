"""`make bench` installs what the benchmarks need and runs every one of them (checked with a dry
run of make, so nothing is installed or run here)."""

from __future__ import annotations

import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")
def test_make_bench_installs_the_bench_extra_then_runs_every_benchmark():
    out = subprocess.run(["make", "-n", "-B", "bench"], cwd=REPO, capture_output=True, text=True,
                         timeout=60, check=True).stdout
    install = out.index("bench]'")  # pip install -e '.[dev,bench]'
    loop = out.index("for b in ")
    assert install < loop, "make bench must install the bench extra before running"
    listed = out[loop:].split(";")[0].split()[3:]
    benches = sorted(str(p.relative_to(REPO)) for p in (REPO / "bench").glob("*.py"))
    assert listed == benches, f"make bench runs {listed}, bench/ holds {benches}"
    extra = tomllib.loads((REPO / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]["bench"]
    assert any(r.startswith("dm_control") for r in extra)  # the IK comparison in bench/teleop.py
