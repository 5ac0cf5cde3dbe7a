"""Temporal ensemble arithmetic against hand-computed cases (1-D actions for readability)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hato_policy.ensemble import TemporalEnsemble, execution_mode


def chunk(*values: float) -> np.ndarray:
    return np.asarray(values, dtype=float)[:, None]


def run(ens: TemporalEnsemble, steps) -> list[float | None]:
    out = []
    for t in steps:
        r = ens.action(t)
        out.append(None if r.action is None else float(r.action[0]))
    return out


def test_mean_averages_every_prediction_for_the_step():
    ens = TemporalEnsemble("mean", horizon=4, action_dim=1)
    ens.add(0, chunk(0, 1, 2, 3))
    assert run(ens, [0]) == [0.0]
    ens.add(1, chunk(10, 11, 12, 13))
    # step 1: (1 + 10) / 2, step 2: (2 + 11) / 2, step 3: (3 + 12) / 2, step 4: only B
    assert run(ens, [1, 2, 3, 4]) == [5.5, 6.5, 7.5, 13.0]
    assert ens.action(4).predictions == 1


def test_exp_weights_the_oldest_prediction_most():
    ens = TemporalEnsemble("exp", horizon=4, action_dim=1, exp_k=math.log(2.0))
    ens.add(0, chunk(0, 1, 2, 3))
    ens.add(1, chunk(10, 11, 12, 13))
    ens.add(2, chunk(20, 21, 22, 23))
    # step 1: weights 1 (oldest, value 1), 1/2 (value 10): (1 + 5) / 1.5 = 4
    # step 2: weights 1, 1/2, 1/4 on 2, 11, 20: (2 + 5.5 + 5) / 1.75
    got = run(ens, [1, 2])
    assert got[0] == pytest.approx(4.0)
    assert got[1] == pytest.approx(12.5 / 1.75)


def test_exp_with_k_zero_is_the_mean():
    a, b = chunk(0, 1, 2, 3), chunk(10, 11, 12, 13)
    e, m = TemporalEnsemble("exp", 4, 1, exp_k=0.0), TemporalEnsemble("mean", 4, 1)
    for ens in (e, m):
        ens.add(0, a)
        ens.add(1, b)
    assert run(e, [1, 2, 3]) == run(m, [1, 2, 3])


def test_out_of_order_chunks_are_ordered_by_their_step_not_their_arrival():
    for mode, expected in (("latest", 10.0), ("exp", 4.0), ("mean", 5.5)):
        ens = TemporalEnsemble(mode, horizon=4, action_dim=1, exp_k=math.log(2.0))
        ens.add(1, chunk(10, 11, 12, 13))  # the newer one arrives first
        ens.add(0, chunk(0, 1, 2, 3))
        assert run(ens, [1]) == [pytest.approx(expected)], mode


def test_late_chunk_contributes_only_its_remaining_rows_and_a_useless_one_is_ignored():
    ens = TemporalEnsemble("mean", horizon=4, action_dim=1)
    ens.add(0, chunk(0, 1, 2, 3))
    assert run(ens, [0, 1]) == [0.0, 1.0]
    # predicted from step 0 but arrives at step 2: its rows for steps 0 and 1 are history
    assert ens.add(0, chunk(100, 101, 102, 103))
    assert run(ens, [2]) == [(2 + 102) / 2]
    assert run(ens, [3, 4]) == [(3 + 103) / 2, (3 + 103) / 2]  # step 4: nothing -> repeat
    assert not ens.add(0, chunk(7, 7, 7, 7))  # covers steps 0..3 only: can never be used
    assert ens.ignored == 1


def test_missing_chunks_hold_nothing_first_then_repeat_the_last_action():
    ens = TemporalEnsemble("latest", horizon=2, action_dim=1)
    r = ens.action(0)
    assert r.action is None and r.source == "none"
    ens.add(1, chunk(5, 6))
    assert run(ens, [1, 2]) == [5.0, 6.0]
    r = ens.action(3)
    assert r.source == "repeat" and float(r.action[0]) == 6.0 and r.predictions == 0
    r = ens.action(9)
    assert r.source == "repeat" and float(r.action[0]) == 6.0


def test_latest_switches_to_each_newer_chunk():
    ens = TemporalEnsemble("latest", horizon=4, action_dim=1)
    ens.add(0, chunk(0, 1, 2, 3))
    assert run(ens, [0, 1]) == [0.0, 1.0]
    ens.add(1, chunk(10, 11, 12, 13))
    assert run(ens, [2, 3, 4]) == [11.0, 12.0, 13.0]


def test_open_loop_executes_eight_steps_of_a_chunk_then_the_newest():
    ens = TemporalEnsemble("open_loop", horizon=16, action_dim=1, open_loop_steps=8)
    ens.add(0, chunk(*range(16)))
    ens.add(2, chunk(*range(100, 116)))  # newer, but the first chunk runs its 8 steps
    assert run(ens, range(8)) == [float(i) for i in range(8)]
    # step 8: switch to the chunk from step 2, its row 6
    assert run(ens, [8]) == [106.0]
    ens.add(5, chunk(*range(200, 216)))  # newer again, but the chunk from step 2 runs 8 steps
    # step 8..15 on that chunk; step 16: newest (start 5), row 11
    assert run(ens, range(9, 16)) == [100.0 + t - 2 for t in range(9, 16)]
    assert run(ens, [16]) == [211.0]


def test_open_loop_goes_on_with_the_current_chunk_when_nothing_newer_came():
    ens = TemporalEnsemble("open_loop", horizon=4, action_dim=1, open_loop_steps=2)
    ens.add(0, chunk(0, 1, 2, 3))
    assert run(ens, [0, 1, 2, 3, 4]) == [0.0, 1.0, 2.0, 3.0, 3.0]
    ens.add(3, chunk(30, 31, 32, 33))  # late: from step 3, arrives at step 5
    assert run(ens, [5]) == [32.0]


def test_committed_prefix_is_the_plan_and_stops_where_no_chunk_covers():
    ens = TemporalEnsemble("inpaint", horizon=4, action_dim=1)
    assert ens.committed(0, 3).shape == (0, 1)
    ens.add(0, chunk(0, 1, 2, 3))
    ens.add(1, chunk(10, 11, 12, 13))
    assert ens.committed(2, 2)[:, 0].tolist() == [6.5, 7.5]  # the mean of both chunks
    assert ens.committed(3, 5)[:, 0].tolist() == [7.5, 13.0]  # nothing covers step 5
    assert ens.committed(3, 0).shape == (0, 1)


def test_inpaint_executes_the_committed_prefix_exactly_then_the_mean():
    ens = TemporalEnsemble("inpaint", horizon=4, action_dim=1)
    ens.add(0, chunk(0, 1, 2, 3))
    assert run(ens, [0]) == [0.0]
    prefix = ens.committed(1, 2)  # sent with the observation of step 1
    assert prefix[:, 0].tolist() == [1.0, 2.0]
    new = np.concatenate([prefix, chunk(50, 60)])  # the server keeps the prefix
    assert run(ens, [1]) == [1.0]
    ens.add(1, new)
    # step 2 was committed: no jump when the new chunk arrives; step 3 averages both chunks
    assert run(ens, [2, 3, 4]) == [2.0, 26.5, 60.0]


def test_inpaint_executes_every_step_as_it_was_committed_while_chunks_keep_arriving():
    rng = np.random.default_rng(0)
    ens = TemporalEnsemble("inpaint", horizon=8, action_dim=2)
    d = 3  # steps that pass while the server computes
    promised: dict[int, np.ndarray] = {}
    ens.add(0, rng.normal(size=(8, 2)))
    for t in range(40):
        got = ens.action(t).action
        if t in promised:
            np.testing.assert_allclose(got, promised[t], atol=1e-12)
        prefix = ens.committed(t + 1, d)
        for i, row in enumerate(prefix):
            promised.setdefault(t + 1 + i, row)
        free = rng.normal(size=(8 - len(prefix), 2))  # a new sample beyond the plan
        ens.add(t + 1, np.concatenate([prefix, free]))
    assert len(promised) >= 38


def test_stored_predictions_are_capped():
    ens = TemporalEnsemble("mean", horizon=4, action_dim=1, max_chunks=2)
    for s, v in ((0, 0.0), (0, 10.0), (0, 20.0)):
        ens.add(s, chunk(v, v, v, v))
    assert ens.chunks == 2
    assert run(ens, [0]) == [15.0]  # the oldest (0) was dropped


@pytest.mark.parametrize("bad", [np.zeros((5, 1)), np.zeros((4, 2)), np.zeros(4),
                                 np.array([[np.nan]] * 4)])
def test_bad_chunks_are_refused_with_a_reason(bad):
    ens = TemporalEnsemble("mean", horizon=4, action_dim=1)
    with pytest.raises(ValueError, match="chunk"):
        ens.add(0, bad)
    assert ens.chunks == 0


def test_parameters_are_checked_and_time_cannot_go_backwards():
    with pytest.raises(ValueError, match="aggregation mode"):
        TemporalEnsemble("median")
    with pytest.raises(ValueError, match="open_loop_steps"):
        TemporalEnsemble("open_loop", horizon=4, open_loop_steps=5)
    ens = TemporalEnsemble()
    ens.action(3)
    with pytest.raises(ValueError, match="backwards"):
        ens.action(2)
    ens.reset()
    assert ens.action(0).source == "none"


def test_auto_is_inpaint_for_a_prefix_trained_policy_and_the_mean_for_any_other():
    assert execution_mode("auto", 10) == "inpaint"
    assert execution_mode("auto", 0) == "mean"
    assert execution_mode("exp", 10) == "exp"  # a mode asked for is kept
    with pytest.raises(ValueError, match="auto or one of"):
        execution_mode("median", 0)


def test_blending_gives_a_late_chunks_jump_back_over_blend_steps():
    """No overlap (a chunk every 4 steps, used on arrival): the new plan is reached in a ramp
    from the last command, not in one jump."""
    ens = TemporalEnsemble("mean", horizon=4, action_dim=1, blend_steps=3)
    ens.add(0, chunk(0, 0, 0, 0))
    assert run(ens, range(4)) == [0, 0, 0, 0]
    ens.add(4, chunk(1, 1, 1, 1))
    assert run(ens, range(4, 8)) == pytest.approx([0.25, 0.5, 0.75, 1.0])
    plain = TemporalEnsemble("mean", horizon=4, action_dim=1)
    plain.add(0, chunk(0, 0, 0, 0))
    plain.add(4, chunk(1, 1, 1, 1))
    assert run(plain, range(8)) == [0, 0, 0, 0, 1, 1, 1, 1]  # blend_steps 0: as before


def test_blending_follows_a_moving_plan_and_takes_out_only_the_jump():
    """A chunk that agrees with the executed plan changes nothing; one offset by 0.4 from it
    joins the mean (which moves 0.2) through a ramp, while the plan's own slope goes on."""
    ens = TemporalEnsemble("mean", horizon=6, action_dim=1, blend_steps=1)
    ens.add(0, chunk(0, 1, 2, 3, 4, 5))
    assert run(ens, [0, 1]) == [0, 1]
    ens.add(2, chunk(2, 3, 4, 5))  # the same plan: no jump
    assert run(ens, [2]) == [2]
    ens.add(3, chunk(3.4, 4.4, 5.4))  # 0.4 above it: the mean of three moves 0.4 / 3
    got = run(ens, [3, 4, 5])
    assert got[0] == pytest.approx(3 + 0.4 / 3 / 2)  # half of the jump at once (k = 1)
    assert got[1:] == pytest.approx([4 + 0.4 / 3, 5 + 0.4 / 3])  # then the new mean


def test_blending_is_part_of_the_committed_plan_and_reset_forgets_it():
    ens = TemporalEnsemble("inpaint", horizon=4, action_dim=1, blend_steps=3)
    ens.add(0, chunk(0, 0, 0, 0))
    run(ens, range(4))
    ens.add(4, chunk(1, 1, 1, 1))
    run(ens, [4])
    assert ens.committed(5, 3)[:, 0] == pytest.approx([0.5, 0.75, 1.0])  # what will be sent
    ens.reset()
    ens.add(0, chunk(1, 1))
    assert run(ens, [0]) == [1]  # no ramp from the last episode's command


@pytest.mark.parametrize("bad", [-1, 65, True])
def test_blend_steps_out_of_range_is_refused(bad):
    with pytest.raises(ValueError, match="blend_steps must be in 0..64"):
        TemporalEnsemble("mean", horizon=4, action_dim=1, blend_steps=bad)
