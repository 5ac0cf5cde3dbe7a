"""``hato collect``: parallel record graphs over seeds, resumable, summary matching the bags."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from hato import collect
from hato.data import bags as bag_tools

pytestmark = [pytest.mark.graph, pytest.mark.slow]


def _bag_seeds(out):
    seeds = []
    for p in bag_tools.find_bags([out / "bags"]):
        meta = bag_tools.episode_metadata(p)
        seeds.append((meta.seed, meta.success, meta.complete))
    return seeds


@pytest.mark.timeout(900)  # each phase has its own deadline, all long for a busy machine
def test_collect_resumes_after_an_interruption_without_repeating_seeds(graph_domain, tmp_path):
    out = tmp_path / "demos"
    # Short episodes (1.5 simulated seconds: they fail) kept all: this is about the bookkeeping.
    cmd = [sys.executable, "-m", "hato.cli.main", "collect", "--task", "block_stacking",
           "--episodes", "3", "--out", str(out), "--keep", "all", "--episode-timeout", "1.5",
           "--settle", "0.2", "--camera-height", "48", "--camera-width", "64"]
    first = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                             start_new_session=True)
    ledger = out / collect.LEDGER
    deadline = time.monotonic() + 150
    while time.monotonic() < deadline and first.poll() is None:
        if ledger.is_file() and ledger.read_text().count("\n") >= 1:
            break
        time.sleep(0.2)
    assert ledger.is_file(), first.communicate(timeout=30)[0]
    os.killpg(first.pid, signal.SIGINT)  # Ctrl-C in the middle of the second episode
    first.communicate(timeout=240)  # a busy machine finishes the interrupted bag slowly
    done_first = set(collect.read_ledger(out))
    assert 1 <= len(done_first) < 3

    second = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert second.returncode == 0, second.stdout[-2000:] + second.stderr[-2000:]
    summary = json.loads(second.stdout.strip().splitlines()[-1])
    assert summary["recorded_now"] == 3 - len(done_first)  # nothing done twice
    seeds = _bag_seeds(out)
    assert sorted(s for s, _, _ in seeds) == [0, 1, 2]  # each seed once, none repeated
    assert all(complete for _, _, complete in seeds)
    assert summary["episodes"] == len(seeds) == 3
    assert summary["successes"] == sum(bool(ok) for _, ok, _ in seeds)
    assert {"task", "episodes", "successes", "seconds", "out"} <= set(summary)
    # a third run finds everything done
    third = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert json.loads(third.stdout.strip().splitlines()[-1])["recorded_now"] == 0

