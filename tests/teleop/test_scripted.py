"""The scripted operator: varied, deterministic per seed, and good enough to do the tasks
through the teleop cores (mapping, IK, hand mapping) on the simulated rig."""

from __future__ import annotations

import numpy as np
import pytest
from hato_teleop.inprocess import observe, run_episode
from hato_teleop.scripted import OperatorObservation, ScriptedOperator

from hato import rig

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def sims():
    from hato_sim.sim import Sim

    out = {t: Sim(t, 0, camera_height=48, camera_width=64)
           for t in ("slippery_handover", "block_stacking", "steak_serving")}
    # Psyonic's thumb: the earlier one cannot hold the bottle.
    out["wine_pouring"] = Sim("wine_pouring", 0, camera_height=48, camera_width=64,
                              thumb="psyonic")
    yield out
    for s in out.values():
        s.close()


def stream(sim, task: str, seed: int, n: int = 150) -> np.ndarray:
    """The first n controller frames the operator produces on a freshly reset sim (no motion:
    the frames only depend on the operator and the initial state)."""
    sim.reset(task, seed)
    op = ScriptedOperator(task, seed)
    obs = OperatorObservation(task=task)
    rows = []
    for k in range(n):
        observe(sim, obs)
        obs.t = k / 72.0
        f = op.step(obs)
        rows.append(np.concatenate([np.r_[f.controllers[s].pose[:3, 3], f.controllers[s].trigger]
                                    for s in rig.SIDES]))
    return np.array(rows)


def test_operator_stream_is_seeded_and_varies(sims):
    sim = sims["block_stacking"]
    a = stream(sim, "block_stacking", 3)
    b = stream(sim, "block_stacking", 3)
    c = stream(sim, "block_stacking", 4)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.01  # another seed: another demonstration
    # It engages with the trigger after a short while, like a person does.
    trig = a[:, 3]
    assert trig[0] == 0.0 and trig.max() > 0.5


@pytest.mark.parametrize("task", ["slippery_handover", "block_stacking", "steak_serving",
                                  "wine_pouring"])
def test_operator_completes_task_through_the_teleop_cores(sims, task):
    r = run_episode(task, 0, sim=sims[task])
    assert r.pickup and r.success, r
    assert r.ik_failures == 0


def test_handover_thumb_is_aimed_in_the_air_then_left_alone(sims):
    """Once the hand goes down on the object the operator lets go of the thumbstick: delayed or
    disturbed thumb readings cannot make it push the thumb off a slippery object."""
    sim = sims["slippery_handover"]

    def right_stream(disturb: bool) -> tuple[list[str], np.ndarray]:
        sim.reset("slippery_handover", 2)
        op = ScriptedOperator("slippery_handover", 2)
        obs = OperatorObservation(task="slippery_handover")
        phases, sticks = [], []
        for k in range(72 * 6):
            observe(sim, obs)
            obs.t = k / 72.0
            if disturb and op.phase not in ("start", "reach"):
                obs.hand_q["right"] = obs.hand_q["right"] + np.deg2rad([0, 0, 0, 0, 25, -30])
            f = op.step(obs)
            phases.append(op.phase)
            sticks.append(f.controllers["right"].thumbstick)
        return phases, np.array(sticks)

    phases, calm = right_stream(False)
    phases_d, shaken = right_stream(True)
    assert phases == phases_d
    reach = [i for i, p in enumerate(phases) if p == "reach"]
    later = [i for i, p in enumerate(phases) if p in ("descend", "grasp", "lift", "carry")]
    assert reach and later, sorted(set(phases))
    assert np.abs(calm[reach]).max() > 0.1  # the thumb is aimed while reaching
    assert np.all(calm[later] == 0.0) and np.all(shaken[later] == 0.0)


def test_unknown_task_is_a_clear_error():
    with pytest.raises(ValueError, match="no scripted operator"):
        ScriptedOperator("juggling", 0)


def test_an_operator_refuses_a_thumb_its_grasps_are_not_tuned_for():
    with pytest.raises(ValueError, match="--thumb psyonic"):
        ScriptedOperator("wine_pouring", 0, thumb="ability")
    with pytest.raises(ValueError, match="thumb must be one of"):
        ScriptedOperator("slippery_handover", 0, thumb="human")
    assert ScriptedOperator("wine_pouring", 0, thumb="psyonic").thumb == "psyonic"


@pytest.mark.parametrize("task", ["slippery_handover", "steak_serving"])
def test_handover_and_serving_also_work_with_psyonics_thumb(task):
    r = run_episode(task, 0, thumb="psyonic")
    assert r.pickup and r.success, r
