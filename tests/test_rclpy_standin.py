"""hato's node code on rclpy's API: every node program runs against a stand-in rclpy that enforces
ROS 2 Jazzy's public signatures (tests/rclpy_jazzy), so that a call real rclpy lacks or a wrong
argument fails here, where no ROS 2 install exists.

The stand-in passes nothing over a wire; publishers serialize every message as rclpy's C layer
converts it, and in graph mode the messages reach the other nodes' callbacks as CDR bytes."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

from hato import roles

REPO = Path(__file__).resolve().parents[1]
HARNESS = REPO / "tests" / "rclpy_jazzy" / "harness.py"
FACTORIES = REPO / "tests" / "rclpy_jazzy" / "hw_factories.py"
BUILTIN_PARAMETERS = {"use_sim_time", "start_type_description_service"}  # rclpy declares them
# Roles run here with the simulation (they need no device); hardware drivers run on test doubles.
SIM_ROLES = [("sim", {}), ("teleop", {}), ("record", {"real_time": False})]
if "deploy" in roles.ROLES:  # the policy node needs no checkpoint when the server is elsewhere
    SIM_ROLES.append(("deploy", {"server": "remote"}))
# Roles whose nodes load a trained checkpoint: run with a tiny one trained for the test.
CHECKPOINT_ROLES = ["inference-server"] if "inference-server" in roles.ROLES else []
sys.path.insert(0, str(FACTORIES.parent))
import hw_factories  # noqa: E402


def _harness(tmp_path: Path, *args: str, timeout: float = 180) -> dict:
    report = tmp_path / "report.json"
    out = subprocess.run([sys.executable, str(HARNESS), "--report", str(report), *args],
                         cwd=tmp_path, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(report.read_text())


def _check_run(run: dict) -> None:
    where = f"{run['module']} {' '.join(run['args'])}"
    assert run["backend_is_standin"], "rclpy did not resolve to the stand-in"
    assert run["error"] is None, f"{where} raised on rclpy's API:\n{run['error']}"
    assert run["status"] == 0, f"{where} exited {run['status']}:\n{run['stderr'][-2000:]}"
    assert run["nodes"], f"{where} built no node"
    for node in run["nodes"]:
        assert node["publishers"] or node["subscriptions"], f"{node['name']} has no topics"
        assert all(t["calls"] >= 1 for t in node["timers"]), (
            f"{node['name']}: a timer never fired")
        for p in node["parameters"]:
            if p["name"] not in BUILTIN_PARAMETERS:
                assert p["description"].strip(), f"{node['name']}: parameter {p['name']} has no description"


def test_the_standin_refuses_what_rclpy_refuses_and_accepts_what_it_accepts():
    out = subprocess.run([sys.executable, str(HARNESS.parent / "selfcheck.py")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    results = json.loads(out.stdout.strip().splitlines()[-1])
    sys.path.insert(0, str(HARNESS.parent))
    text = (HARNESS.parent / "selfcheck.py").read_text()
    accepted = text[text.index("ACCEPTED = {"):]
    for name, result in results.items():
        if f'"{name}"' in accepted:
            assert result == "accepted", f"the stand-in refuses a valid call ({name}): {result}"
        else:
            assert result.startswith("raised"), f"the stand-in accepts {name!r}, rclpy does not"
    assert len(results) >= 40


@pytest.mark.slow
@pytest.mark.parametrize(("role", "options"), SIM_ROLES, ids=[r for r, _ in SIM_ROLES])
def test_every_node_of_a_sim_role_runs_on_rclpy(role, options, tmp_path):
    report = _harness(tmp_path, "--role", role,
                      *[f"--option={k}={json.dumps(v)}" for k, v in options.items()])
    specs = roles.build(role, roles.RoleOptions(**options))
    assert [r["module"] for r in report["runs"]] == [s.module for s in specs]
    for run, spec in zip(report["runs"], specs, strict=True):
        _check_run(run)
        assert run["nodes"][0]["name"] == spec.name  # the role's -r __node:= remap took effect
        declared = {p["name"]: p["value"] for p in run["nodes"][0]["parameters"]}
        for key, value in spec.params.items():
            assert declared.get(key) == value, f"{spec.name}: {key} = {declared.get(key)!r}"


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory) -> Path:
    """A policy trained for a few steps on a small synthetic dataset (seconds)."""
    from hato_policy.config import load_config
    from hato_policy.train import train

    from hato.data import synthetic

    root = tmp_path_factory.mktemp("standin_policy")
    dataset = synthetic.write_mapped_dataset(root / "ds", episodes=4, steps=20,
                                             image_size=(24, 32))
    cfg = load_config("cpu-small", overrides=[
        "model.image_size=[24,32]", "model.resnet.width=4", "model.resnet.feature_dim=8",
        "model.mlp_hidden=32", "model.mlp_out=16", "model.unet.dims=[16,32]",
        "model.unet.step_embed_dim=16", "train.batch_size=8", "train.warmup_steps=1",
        "train.num_workers=0", "train.checkpoint_every=100000"])
    return train(cfg, dataset, root / "run", max_steps=2, progress=False, log=lambda s: None)


@pytest.mark.slow
@pytest.mark.parametrize("role", CHECKPOINT_ROLES)
def test_the_nodes_that_load_a_checkpoint_run_on_rclpy(role, tiny_checkpoint, tmp_path):
    options = {"checkpoint": str(tiny_checkpoint), "device": "cpu"}
    report = _harness(tmp_path, "--role", role,
                      *[f"--option={k}={json.dumps(v)}" for k, v in options.items()])
    specs = roles.build(role, roles.RoleOptions(**options))
    assert [r["module"] for r in report["runs"]] == [s.module for s in specs]
    for run, spec in zip(report["runs"], specs, strict=True):
        _check_run(run)
        declared = {p["name"]: p["value"] for p in run["nodes"][0]["parameters"]}
        assert declared.get("checkpoint") == str(tiny_checkpoint), spec.name


@pytest.mark.slow
@pytest.mark.parametrize("module", sorted(hw_factories.FACTORIES))
def test_every_hardware_driver_runs_on_rclpy_against_its_test_double(module, tmp_path):
    spec = next(s for s in roles.build("teleop", roles.RoleOptions(driver="hw", source="oculus"))
                if s.module == module)
    args = spec.command(sys.executable)[3:]
    run = _harness(tmp_path, "--factory", f"{FACTORIES}:{hw_factories.FACTORIES[module]}",
                   module, *args)
    _check_run(run)
    published = sum(p["published"] for p in run["nodes"][0]["publishers"])
    assert published > 0, f"{module} published nothing in its run"


@pytest.mark.slow
def test_the_teleop_graph_runs_on_rclpy_with_messages_between_nodes(tmp_path):
    report = _harness(tmp_path, "--role", "teleop", "--graph", "4")
    assert report["error"] is None, report["error"]
    assert report["status"] == 0, report["stderr"][-2000:]
    assert report["problems"] == [], report["problems"]  # no type or QoS mismatch on any topic
    nodes = {n["name"]: n for n in report["nodes"]}

    def received(node: str, topic: str) -> int:
        return next(s["received"] for s in nodes[node]["subscriptions"] if s["topic"] == topic)

    from hato import topics

    for side in ("left", "right"):
        assert received(f"{side}_arm_ik_controller", topics.arm_joint_states(side)) > 0
        assert received(f"{side}_arm_ik_controller", topics.quest_pose(side)) > 0
        assert received("sim_bridge", topics.arm_joint_command(side)) > 0, (
            f"the IK controller's {side} commands never reached the sim")
        assert received("sim_bridge", topics.hand_joint_command(side)) > 0


def _setup_nodes(folder: Path) -> dict[str, str]:
    for node in ast.walk(ast.parse((folder / "setup.py").read_text())):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "NODES":
            return ast.literal_eval(node.value)
    return {}


def test_every_node_program_is_run_by_one_of_these_tests():
    covered = {s.module for role, opts in SIM_ROLES
               for s in roles.build(role, roles.RoleOptions(**opts))} | set(hw_factories.FACTORIES)
    covered |= {s.module for role in CHECKPOINT_ROLES
                for s in roles.build(role, roles.RoleOptions(checkpoint="any"))}
    programs = set()
    for role in roles.ROLES:
        for driver in roles.DRIVERS:
            source = "scripted" if driver == "sim" else "oculus"
            try:
                programs |= {s.module for s in roles.build(
                    role, roles.RoleOptions(driver=driver, source=source))}
            except ValueError:  # a role that exists for one driver only
                continue
    for folder in ("hato_teleop", "hato_drivers", "hato_sim", "hato_policy"):
        programs |= set(_setup_nodes(REPO / folder).values())
    programs.add("hato.recording.recorder_node")
    missing = sorted(programs - covered)
    assert not missing, (f"{missing} never run on the rclpy stand-in: add their role to SIM_ROLES "
                         "or a test double to tests/rclpy_jazzy/hw_factories.py")


def test_the_graph_commands_run_on_rclpy_or_say_what_to_use_instead():
    out = subprocess.run([sys.executable, str(HARNESS.parent / "cli_check.py")],
                         capture_output=True, text=True, timeout=180)
    assert out.returncode == 0, out.stderr[-3000:]
    results = json.loads(out.stdout.strip().splitlines()[-1])
    for name, r in results.items():
        assert r["error"] is None, f"`hato {name}` raised on rclpy:\n{r['error']}"
    assert results["topic pub"]["rc"] == 0
    assert results["record start"]["rc"] == 2
    assert "no recorder is listening" in results["record start"]["stderr"]
    assert results["topic echo"]["rc"] == 1  # nothing published: no message within the timeout
