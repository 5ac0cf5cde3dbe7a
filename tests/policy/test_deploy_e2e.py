"""End to end: a tiny checkpoint trained here is deployed with `hato up deploy` (sim bridge,
inference server and policy node, each its own process) and its commands move the simulated
arms; `hato eval sim` refuses the checkpoint's own training seeds."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from hato import rig, topics
from hato_policy import checkpoint

pytestmark = [pytest.mark.graph, pytest.mark.slow]

TINY = ["model.unet.dims=[16,32]"]


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    pytest.importorskip("hato_policy.runner")
    from hato_policy.config import load_config
    from hato_policy.train import train

    from hato.data import synthetic
    from hato.data.build import BuildConfig, build_dataset
    from hato.data.typestore import get_typestore

    root = tmp_path_factory.mktemp("tiny")
    ts = get_typestore()
    bags = []
    for i in range(2):
        p = root / "bags" / f"ep{i}"
        synthetic.write_episode(p, ts, synthetic.SynthSpec(duration_s=2.0, seed=40 + i,
                                                           offset=0.01 * i))
        bags.append(p)
    build_dataset(bags, root / "dataset", BuildConfig(image_size=(24, 32), test_fraction=0.0,
                                                      subsets=()), progress=False)
    cfg = load_config("cpu-small", overrides=TINY)
    return train(cfg, root / "dataset", root / "run", max_steps=2, progress=False)


def test_a_trained_checkpoint_drives_the_sim_through_the_deploy_graph(graph_domain,
                                                                      tiny_checkpoint, tmp_path):
    from hato import graph
    from hato.graph.msgs import get_message

    log = open(tmp_path / "up.log", "w")  # noqa: SIM115
    up = subprocess.Popen(
        [sys.executable, "-m", "hato.cli.main", "up", "deploy", "--driver", "sim", "--task",
         "slippery_handover", "--checkpoint", str(tiny_checkpoint), "--aggregate", "inpaint",
         "-p", "sim_bridge:camera_height:=48", "-p", "sim_bridge:camera_width:=64",
         "--duration", "90"], env=dict(os.environ), stdout=log, stderr=subprocess.STDOUT)
    graph.init(args=[])
    node = graph.Node("deploy_probe")
    got: dict[str, list] = {"chunks": [], "cmd": [], "state": [], "status": []}
    qos = graph.topic_qos
    node.create_subscription(get_message("hato_msgs/msg/ActionChunk"),
                             topics.POLICY_ACTION_CHUNK, got["chunks"].append,
                             qos(topics.POLICY_ACTION_CHUNK))
    node.create_subscription(get_message("sensor_msgs/msg/JointState"),
                             topics.arm_joint_command("left"), got["cmd"].append,
                             qos(topics.arm_joint_command("left")))
    node.create_subscription(get_message("sensor_msgs/msg/JointState"),
                             topics.arm_joint_states("left"), got["state"].append,
                             qos(topics.arm_joint_states("left")))
    node.create_subscription(get_message("diagnostic_msgs/msg/DiagnosticStatus"),
                             topics.POLICY_STATUS, got["status"].append,
                             qos(topics.POLICY_STATUS))
    ex = graph.executors.SingleThreadedExecutor()
    ex.add_node(node)

    def executing() -> bool:
        return any(m.message == "executing" for m in got["status"])

    def prefixed() -> bool:
        # the first chunks come from observations sent before any plan existed: no prefix yet
        return any(m.prefix_length > 0 for m in got["chunks"])

    try:
        end = time.monotonic() + 80.0
        while time.monotonic() < end and up.poll() is None:
            ex.spin_once(timeout_sec=0.1)
            if executing() and len(got["chunks"]) >= 3 and len(got["cmd"]) >= 50 and prefixed():
                break
        ex.spin_once(timeout_sec=0.5)
    finally:
        up.terminate()
        up.wait(20)
        log.close()
        ex.shutdown()
        node.destroy_node()
        graph.shutdown()
    text = (tmp_path / "up.log").read_text()[-3000:]
    assert executing(), text
    assert len(got["chunks"]) >= 3, text
    c = got["chunks"][-1]
    horizon = checkpoint.load(tiny_checkpoint).config.model.horizon  # the preset's
    assert (c.horizon, c.action_dim) == (horizon, rig.ACTION_DIM)
    assert prefixed(), "inpaint sent no committed prefix"
    # the sim bridge followed the policy's commands: the measured arm is where they point
    names = rig.arm_joint_names("left")
    q_cmd = np.array(got["cmd"][-1].position)
    q0 = np.array(got["state"][0].position)
    q1 = np.array(got["state"][-1].position)
    assert list(got["cmd"][-1].name) == names
    assert np.abs(q1 - q0).max() > 1e-3, "the arm never moved"
    assert np.abs(q1 - q_cmd).max() < np.abs(q0 - q_cmd).max()


def test_eval_refuses_the_training_seeds(tiny_checkpoint):
    from hato_policy.runner import PolicyRunner

    seeds = PolicyRunner.from_checkpoint(tiny_checkpoint, device="cpu").train_seeds
    assert seeds, "the checkpoint does not know its training seeds"
    out = subprocess.run([sys.executable, "-m", "hato.cli.main", "eval", "sim", "--checkpoint",
                          str(tiny_checkpoint), "--trials", "2", "--seeds", str(seeds[0]),
                          "99", "--quiet"], capture_output=True, text=True)
    assert out.returncode == 2, out.stdout + out.stderr
    assert f"seeds [{seeds[0]}] were used to train" in out.stderr


def test_eval_sim_plays_seeded_trials_and_records_them(graph_domain, tiny_checkpoint, tmp_path):
    out = tmp_path / "eval"
    r = subprocess.run([sys.executable, "-m", "hato.cli.main", "eval", "sim", "--checkpoint",
                        str(tiny_checkpoint), "--trials", "2", "--time-limit", "2",
                        "--aggregate", "mean", "--out", str(out), "--record",
                        str(tmp_path / "bags"), "--quiet"],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-3000:]
    import json

    data = json.loads((out / "trials.json").read_text())
    trials = data["trials"]
    assert [t["seed"] for t in trials] == [10_000, 10_001]
    for t in trials:
        assert t["end"] in ("time_limit", "success"), t
        assert t["sim_time"] >= 2.0 or t["success"]
        assert t["chunks"] > 0, t  # the policy acted in every trial
    assert "| mean | " in (out / "table.md").read_text()
    assert (out / "results.png").exists()
    from hato.data.bags import find_bags

    bags = find_bags([tmp_path / "bags"])
    assert len(bags) == 2, list((tmp_path / "bags").iterdir())
