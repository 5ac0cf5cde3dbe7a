"""The policy node's core (hold, stale server, refused chunks, inpaint prefix) and the server's
newest-observation slot, without any graph."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from hato_policy.control import (
    EPISODE_STEPS,
    EXECUTING,
    REPEATING,
    STALE,
    WAITING,
    PolicyController,
)
from hato_policy.serving import InferenceWorker, LatestSlot

from hato import rig

from .conftest import measured

SL = rig.action_slices()


def chunk_from(base: np.ndarray, horizon: int = 16, step: float = 0.01) -> np.ndarray:
    """A chunk moving the first joint by ``step`` rad per row."""
    c = np.tile(base, (horizon, 1))
    c[:, 0] += step * np.arange(1, horizon + 1)
    return c


def test_holds_the_measured_position_before_the_first_chunk():
    core = PolicyController("mean", server_timeout=0.5)
    m = measured()
    for i in range(3):
        t = core.tick(0.1 * i, m + 0.001 * i)  # the arm creeps: the hold stays where it began
        assert t.state == WAITING
        np.testing.assert_allclose(t.command, m)
    assert core.counters.holds == 3
    assert core.tick(0.3, None).command is None  # no rig state: nothing is sent


def test_executes_chunks_then_holds_when_the_server_goes_stale_and_resumes():
    core = PolicyController("latest", server_timeout=0.5)
    m = measured()
    core.tick(0.0, m)  # step 0, waiting
    assert core.on_chunk(0, chunk_from(m), now=0.05)
    t = core.tick(0.1, m)  # step 1 -> row 1
    assert t.state == EXECUTING
    assert t.command[0] == pytest.approx(m[0] + 0.02)
    # no chunk for longer than the timeout: hold where the arm is then
    here = m.copy()
    here[0] += 0.03
    t = core.tick(0.6, here)
    assert t.state == STALE
    np.testing.assert_allclose(t.command, here)
    t2 = core.tick(0.7, here + 0.01)
    np.testing.assert_allclose(t2.command, here)
    # the server comes back: executing again, limited from the held command
    assert core.on_chunk(3, chunk_from(here, step=0.2), now=0.75)
    t = core.tick(0.8, here)  # step 4 -> row 1 of the new chunk = +0.4 rad: speed-limited
    assert t.state == EXECUTING
    assert t.command[0] == pytest.approx(here[0] + 1.5 * 0.1)


def test_repeats_the_last_action_when_chunks_run_out_but_the_server_is_alive():
    core = PolicyController("mean", server_timeout=10.0)
    m = measured()
    core.tick(0.0, m)
    core.on_chunk(0, chunk_from(m, horizon=2), now=0.0)
    a = core.tick(0.1, m).command
    t = core.tick(0.2, m)
    assert t.state == REPEATING
    np.testing.assert_allclose(t.command, a)


@pytest.mark.parametrize("bad", ["nan", "range", "shape"])
def test_bad_chunks_are_refused_counted_and_never_executed(bad):
    core = PolicyController("mean")
    m = measured()
    core.tick(0.0, m)
    c = chunk_from(m)
    if bad == "nan":
        c[4, 3] = np.nan
    elif bad == "range":
        c[:, SL["right_arm"].start] = 9.0
    else:
        c = np.zeros((20, rig.ACTION_DIM))
    assert not core.on_chunk(0, c, now=0.0)
    assert core.counters.refused == 1 and "refused" in core.counters.last_refusal
    t = core.tick(0.1, m)
    assert t.state == WAITING  # nothing valid arrived
    np.testing.assert_allclose(t.command, m)


def test_chunks_from_before_an_episode_reset_are_ignored():
    core = PolicyController("mean")
    m = measured()
    for i in range(5):
        core.tick(0.1 * i, m)
    core.new_episode()  # the episode's steps start at the next multiple of EPISODE_STEPS
    assert core.episode_start == EPISODE_STEPS
    assert not core.on_chunk(3, chunk_from(m), now=0.5)
    assert core.counters.ignored == 1
    t = core.tick(0.5, m)
    assert t.state == WAITING and t.step == EPISODE_STEPS
    assert core.on_chunk(EPISODE_STEPS, chunk_from(m), now=0.55)
    assert core.tick(0.6, m).state == EXECUTING
    core.new_episode()  # at once again: the next multiple, never the same steps twice
    assert core.episode_start == 2 * EPISODE_STEPS


def test_inpaint_prefix_covers_the_measured_latency_plus_one_step():
    core = PolicyController("inpaint")
    m = measured()
    core.tick(0.0, m)
    assert core.prefix(0) is None  # no plan yet
    core.observation_sent(0, 0.0)
    c = chunk_from(m)
    core.on_chunk(0, c, now=0.25)  # 250 ms round trip = 3 steps at 10 Hz
    core.tick(0.3, m)
    p = core.prefix(1)
    assert p.shape == (4, rig.ACTION_DIM)
    np.testing.assert_allclose(p, c[1:5])
    assert PolicyController("mean").prefix(0) is None


def test_one_observation_in_flight_until_answered_or_lost():
    core = PolicyController("mean", rate_hz=30.0)
    m = measured()
    assert core.observation_due(0.0)
    core.tick(0.0, m)
    core.observation_sent(0, 0.0)
    assert not core.observation_due(1 / 30)  # unanswered: the tick sends nothing
    assert core.on_chunk(0, chunk_from(m), now=0.05)
    assert core.observation_due(0.05)  # answered: the next tick sends again
    core.observation_sent(2, 2 / 30)
    # the round trip was 50 ms: an observation unanswered for 100 ms (three 30 Hz periods
    # here) counts as lost and is sent again
    assert not core.observation_due(2 / 30 + 0.09)
    assert core.observation_due(2 / 30 + 0.1)
    # a chunk from an older observation does not answer the newer one
    core.observation_sent(5, 0.2)
    core.on_chunk(4, chunk_from(m), now=0.21)
    assert not core.observation_due(0.22)
    core.new_episode()
    assert core.observation_due(0.23)


def test_the_slot_keeps_only_the_newest_observation():
    slot = LatestSlot()
    for step in range(5):
        slot.put(step, f"obs{step}")
    req = slot.take(timeout=0.0)
    assert req.step == 4 and req.payload == "obs4"
    assert slot.replaced == 4
    assert slot.take(timeout=0.0) is None


def test_the_worker_predicts_from_the_newest_observation_while_it_is_busy():
    slot = LatestSlot()
    gate = threading.Event()
    seen: list[int] = []
    published: list[int] = []

    def predict(req):
        seen.append(req.step)
        if req.step == 0:
            gate.wait(5.0)  # busy on step 0 while steps 1..9 arrive
        return np.zeros((16, 24))

    w = InferenceWorker(slot, predict, lambda req, c, dt: published.append(req.step))
    w.start()
    try:
        slot.put(0, None)
        deadline = time.monotonic() + 5.0
        while not seen and time.monotonic() < deadline:
            time.sleep(0.005)
        for step in range(1, 10):
            slot.put(step, None)
        gate.set()
        deadline = time.monotonic() + 5.0
        while len(published) < 2 and time.monotonic() < deadline:
            time.sleep(0.005)
    finally:
        w.stop()
    assert seen == [0, 9]  # steps 1..8 were superseded, never predicted
    assert published == [0, 9]
    assert slot.replaced == 8
    assert w.stats.total == 2


def test_a_failing_prediction_is_counted_and_the_worker_goes_on():
    slot = LatestSlot()
    errors, published = [], []

    def predict(req):
        if req.step == 1:
            raise ValueError("observation field touch missing")
        return np.zeros((16, 24))

    w = InferenceWorker(slot, predict, lambda r, c, dt: published.append(r.step),
                        lambda r, e: errors.append(str(e)))
    w.start()
    try:
        slot.put(1, None)
        deadline = time.monotonic() + 5.0
        while not errors and time.monotonic() < deadline:
            time.sleep(0.005)
        slot.put(2, None)
        while not published and time.monotonic() < deadline:
            time.sleep(0.005)
    finally:
        w.stop()
    assert errors == ["observation field touch missing"] and published == [2]
    assert w.failures == 1


def test_a_new_horizon_or_mode_from_the_server_keeps_the_nodes_blending():
    core = PolicyController("mean", 16, blend_steps=8)
    assert core.ensemble.blend_steps == 8
    core.set_horizon(24, "inpaint")
    assert (core.horizon, core.aggregate, core.ensemble.mode) == (24, "inpaint", "inpaint")
    assert core.ensemble.blend_steps == 8
