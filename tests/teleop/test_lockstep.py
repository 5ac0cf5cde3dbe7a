"""The lockstep clock: the sim advances a tick only once every controller answered the last, so
one seed gives one episode whatever the machine's speed."""

from __future__ import annotations

import numpy as np
import pytest

from hato.lockstep import TickGate


def test_tick_gate_fires_once_all_inputs_of_a_tick_are_in():
    fired, repeated = [], []
    gate = TickGate(["a", "b"], fired.append, repeated.append)
    gate.feed("a", 10)
    assert fired == []
    gate.feed("b", 5)  # an older stamp on the other input: not the same tick
    assert fired == []
    gate.feed("b", 10)
    assert fired == [10]
    gate.feed("a", 10)  # the tick again (a re-send): answered again, not computed again
    assert fired == [10] and repeated == [10]
    gate.feed("a", 7)  # stale: ignored
    gate.feed("b", 20)
    gate.feed("a", 20)
    assert fired == [10, 20] and gate.ticks == 2
    with pytest.raises(KeyError, match="not an input"):
        gate.feed("c", 30)
    with pytest.raises(ValueError):
        TickGate([], fired.append)


@pytest.mark.graph
@pytest.mark.slow
@pytest.mark.timeout(900)  # two episodes, each allowed 300 s of wall time on a busy machine
def test_two_lockstep_runs_of_one_seed_are_the_same_episode(graph_domain, tmp_path):
    from hato_teleop.graph_episode import run

    runs = []
    for k in range(2):
        log = tmp_path / str(k)
        log.mkdir()
        runs.append(run("block_stacking", 0, max_sim_time=14.0, wall_timeout=300.0,
                        clock="lockstep", joints=True, log_dir=str(log)))
    a, b = runs
    assert a.success and b.success, (a, b)
    common = sorted(set(a.joints) & set(b.joints))
    # every tick is published once; the two watchers saw nearly all of them
    assert len(common) >= 0.95 * min(len(a.joints), len(b.joints)) and len(common) > 800
    qa = np.array([a.joints[t] for t in common])
    qb = np.array([b.joints[t] for t in common])
    assert np.ptp(qa, axis=0).max() > 0.3  # the arms did move
    np.testing.assert_allclose(qa, qb, rtol=0, atol=1e-9)
    # states come on the 10 ms ticks only (the watcher may miss one under load: KEEP_LAST)
    steps = np.diff(common)
    assert np.all(steps % 10_000_000 == 0) and np.median(steps) == 10_000_000
