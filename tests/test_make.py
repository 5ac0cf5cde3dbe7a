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


def test_every_benchmark_has_its_last_line_quoted_in_benchmarks_md():
    import json
    import re

    text = (REPO / "BENCHMARKS.md").read_text()
    quoted = re.findall(r"^`(\{.*\})`$", text, re.M)
    for line in quoted:
        json.loads(line)  # quoted verbatim: each one is the JSON object a benchmark printed
    for bench in sorted((REPO / "bench").glob("*.py")):
        name = f"bench/{bench.name}"
        assert name in text, f"BENCHMARKS.md has no section for {name}"
        after = text[text.index(name):]
        nxt = after.find("\n## ", 1)
        assert re.search(r"^`\{.*\}`$", after[:nxt if nxt > 0 else None], re.M), (
            f"BENCHMARKS.md quotes no last line of {name} in its section")
