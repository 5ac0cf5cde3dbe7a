"""The lockstep clock's modelled inference delay without a graph: steps, samples, options."""

from __future__ import annotations

import argparse
import json

import pytest
from hato_policy.control import LockstepDelay, delay_steps
from hato_policy.evaluate import EvalPlan, _delay_options, load_delay_samples, table_markdown

from hato import roles


def test_round_trips_become_the_control_step_they_are_used_at():
    # within a period: the next step; 1.2 periods: the second; exactly 3 periods: the third
    assert delay_steps([0.0, 0.05, 0.1, 0.12, 0.3, 0.79]) == [1, 1, 1, 2, 3, 8]
    assert delay_steps([0.25], rate_hz=20.0) == [5]
    with pytest.raises(ValueError, match="round trip"):
        delay_steps([0.1, float("nan")])
    with pytest.raises(ValueError, match="round trip"):
        delay_steps([-0.1])


def test_a_fixed_delay_is_the_same_for_every_observation():
    d = LockstepDelay(5)
    assert {d.for_observation(seed, step) for seed in (0, 7) for step in range(30)} == {5}
    with pytest.raises(ValueError, match="at least 1"):
        LockstepDelay(0)
    with pytest.raises(ValueError, match=r"at least 1 step, got \[0\]"):
        LockstepDelay(1, (2, 0))


def test_sampled_delays_follow_the_samples_and_the_seed():
    d = LockstepDelay(1, (1, 1, 1, 6))
    draws = [d.for_observation(10000, step) for step in range(400)]
    assert set(draws) == {1, 6}
    assert 0.15 < draws.count(6) / len(draws) < 0.35  # one sample in four
    assert draws == [d.for_observation(10000, step) for step in range(400)]
    assert draws != [d.for_observation(10001, step) for step in range(400)]


def _args(**kw) -> argparse.Namespace:
    base = {"delay": None, "delay_file": None, "clock": "lockstep"}
    return argparse.Namespace(**{**base, **kw})


def test_delay_options_are_checked_and_refused_off_lockstep(tmp_path):
    assert _delay_options(_args()) == (1, [])
    assert _delay_options(_args(delay=5)) == (5, [])
    with pytest.raises(ValueError, match="at least 1"):
        _delay_options(_args(delay=0))
    with pytest.raises(ValueError, match="lockstep"):
        _delay_options(_args(delay=3, clock="real"))
    f = tmp_path / "trips.json"
    f.write_text(json.dumps([0.05, 0.32]))
    with pytest.raises(ValueError, match="exclude each other"):
        _delay_options(_args(delay=2, delay_file=str(f)))
    assert _delay_options(_args(delay_file=str(f))) == (1, [1, 4])
    with pytest.raises(ValueError, match="lockstep"):
        _delay_options(_args(delay_file=str(f), clock="real"))


def test_delay_files_take_three_shapes_and_name_what_is_wrong(tmp_path):
    f = tmp_path / "d.json"
    f.write_text(json.dumps({"round_trips_s": [0.2, 0.45]}))
    assert load_delay_samples(f) == [2, 5]
    f.write_text(json.dumps({"trials": [{"round_trips_s": [0.1, 0.21]}, {"round_trips_s": []},
                                        {"round_trips_s": [0.6]}]}))
    assert load_delay_samples(f) == [1, 3, 6]
    for bad, match in (("[]", "no round trips"), ('{"trials": []}', "no round trips"),
                       ("[0.1, -1]", "round trip"), ("{not json", "d.json"),
                       ('["x"]', "d.json")):
        f.write_text(bad)
        with pytest.raises(ValueError, match=match):
            load_delay_samples(f)
    with pytest.raises(ValueError, match="missing.json"):
        load_delay_samples(tmp_path / "missing.json")


def test_the_table_names_the_delay_it_was_measured_under():
    plan = EvalPlan(["runs/a"], ["mean"], "slippery_handover", [1, 2], clock="lockstep",
                    delay=5)
    assert "clock lockstep (delay 5 steps)" in table_markdown(plan, [], 30.0)
    plan.delay_samples = [1, 2, 2]
    assert "delay drawn from 3 measured round trips" in table_markdown(plan, [], 30.0)
    plan.clock = "real"
    assert "delay" not in table_markdown(plan, [], 30.0)


def _deploy(**kw) -> dict:
    opts = roles.RoleOptions(checkpoint="ck", clock="lockstep", **kw)
    return {s.name: s.params for s in roles.build("deploy", opts)}


def test_the_deploy_role_passes_the_delay_to_the_policy_node_only_on_lockstep():
    assert _deploy(latency_steps=3)["policy_node"]["lockstep_latency_steps"] == 3
    params = _deploy(latency_samples=(1, 4))["policy_node"]
    assert params["lockstep_latency_samples"] == [1, 4]
    assert "lockstep_latency_steps" not in params
    assert "lockstep_latency_steps" not in _deploy()["policy_node"]  # the default: 1 step
    with pytest.raises(ValueError, match="lockstep clock"):
        roles.build("deploy", roles.RoleOptions(checkpoint="ck", latency_steps=3))
    with pytest.raises(ValueError, match="inference server"):
        _deploy(latency_steps=3, server="none")
    with pytest.raises(ValueError, match="at least 1"):
        _deploy(latency_steps=0)


def test_the_deploy_role_passes_sampler_overrides_to_the_server():
    server = _deploy(sampler="ddim", inference_steps=4)["inference_server"]
    assert server["sampler"] == "ddim" and server["inference_steps"] == 4
    plain = _deploy()["inference_server"]
    assert "sampler" not in plain and "inference_steps" not in plain
    with pytest.raises(ValueError, match="inference_steps"):
        _deploy(inference_steps=-1)


def test_the_deploy_role_passes_blending_to_the_policy_node_only_when_asked():
    assert _deploy(blend_steps=8)["policy_node"]["blend_steps"] == 8
    assert _deploy(blend_steps=0)["policy_node"]["blend_steps"] == 0  # off, asked for
    assert "blend_steps" not in _deploy()["policy_node"]  # the node's default


def _latency_bench():
    import importlib.util

    spec = importlib.util.spec_from_file_location("latency_bench", "bench/latency.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def test_the_sweeps_plot_draws_earlier_runs_beside_this_one(tmp_path):
    bench = _latency_bench()
    before = {"success_by_delay": {"mean": {"1": 20, "5": 10}}, "seeds": 20, "horizon": 16,
              "blend_steps": 0}
    assert bench.run_label(before) == "H16"
    assert bench.run_label({**before, "blend_steps": 8}) == "H16 blend 8"
    path = tmp_path / "latency.png"
    bench.plot({"mean": {"1": 19, "5": 17}}, 20, "slippery_handover", path, "H24", [before])
    assert path.stat().st_size > 1000


def test_the_sweep_reuses_a_delay_measured_with_the_same_plan(tmp_path):
    """The cache key must match what hato eval sim writes into trials.json."""
    from dataclasses import asdict

    bench = _latency_bench()
    args = bench.parse_args(["--checkpoint", "ck", "--aggregate", "mean", "--trials", "2",
                             "--out", str(tmp_path)])
    plan = EvalPlan(["ck"], ["mean"], "slippery_handover", [10000, 10001], clock="lockstep",
                    delay=5)
    trials = [{"seed": 10000}]
    f = tmp_path / "trials.json"
    f.write_text(json.dumps({"plan": asdict(plan), "summary": [], "trials": trials}))
    assert bench._cached(args, 5, tmp_path) is None  # stopped after one trial of two
    f.write_text(json.dumps({"plan": asdict(plan), "summary": [], "trials": trials * 2}))
    assert bench._cached(args, 5, tmp_path) is not None
    assert bench._cached(args, 8, tmp_path) is None  # another delay
    args.blend_steps = 8
    assert bench._cached(args, 5, tmp_path) is None  # another blending
