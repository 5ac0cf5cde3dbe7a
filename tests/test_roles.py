"""Roles: what `hato up` starts for each role and driver."""

from __future__ import annotations

import subprocess
import sys

import pytest

from hato import roles


def _modules(role: str, **kw) -> list[str]:
    return [s.module for s in roles.build(role, roles.RoleOptions(**kw))]


def test_driver_swaps_the_rig_and_nothing_else():
    sim = roles.build("teleop", roles.RoleOptions(driver="sim", source="oculus"))
    hw = roles.build("teleop", roles.RoleOptions(driver="hw", source="oculus"))
    rig_modules = {"hato_sim.sim_bridge", "hato_drivers.ur5e_driver",
                   "hato_drivers.ability_hand_driver", "hato_drivers.realsense_camera"}
    strip = lambda specs: [(s.name, s.module, s.params) for s in specs if s.module not in rig_modules]  # noqa: E731
    assert strip(sim) == strip(hw)
    assert [s.module for s in sim if s.module in rig_modules] == ["hato_sim.sim_bridge"]
    assert sorted(s.name for s in hw if s.module in rig_modules) == [
        "head_camera", "left_hand_driver", "left_ur5e_driver", "left_wrist_camera",
        "right_hand_driver", "right_ur5e_driver", "right_wrist_camera"]


def test_record_role_adds_the_recorder_to_teleop():
    assert _modules("record") == _modules("teleop") + ["hato.recording.recorder_node"]
    assert _modules("teleop", record=True) == _modules("record")


def test_fast_simulation_puts_the_other_nodes_on_sim_time():
    specs = roles.build("record", roles.RoleOptions(real_time=False))
    for s in specs:
        if s.module == "hato_sim.sim_bridge":
            assert s.params["real_time"] is False and "use_sim_time" not in s.params
        else:
            assert s.params.get("use_sim_time") is True, s.name


def test_bad_role_options_are_named():
    with pytest.raises(ValueError, match="unknown role 'dance'"):
        roles.build("dance", roles.RoleOptions())
    with pytest.raises(ValueError, match="driver must be one of"):
        roles.build("teleop", roles.RoleOptions(driver="gazebo"))
    with pytest.raises(ValueError, match="scripted operator reads the simulation"):
        roles.build("teleop", roles.RoleOptions(driver="hw", source="scripted"))


def test_up_list_prints_runnable_commands():
    out = subprocess.run([sys.executable, "-m", "hato.cli.main", "up", "teleop", "--driver", "hw",
                          "--list", "-p", "left_arm_ik_controller:mode:=delta"],
                         capture_output=True, text=True, check=True).stdout.splitlines()
    quest = next(line for line in out if "quest_reader" in line)
    assert "-p source:=oculus" in quest  # hardware defaults to the Quest app
    assert all("-p left_arm_ik_controller:mode:=delta" in line for line in out)


def test_deploy_role_runs_server_and_policy_node_beside_the_rig():
    o = dict(checkpoint="ckpt", aggregate="inpaint")
    assert _modules("deploy", **o) == ["hato_sim.sim_bridge", "hato_policy.inference_server",
                                       "hato_policy.policy_node"]
    assert _modules("deploy", server="remote", **o)[-1] == "hato_policy.policy_node"
    assert "hato_policy.inference_server" not in _modules("deploy", server="remote", **o)
    hw = _modules("deploy", driver="hw", **o)
    assert "hato_sim.sim_bridge" not in hw and "hato_drivers.ur5e_driver" in hw
    specs = roles.build("deploy", roles.RoleOptions(server="none", **o))
    node = specs[-1]
    assert node.params["mode"] == "sync" and node.params["checkpoint"] == "ckpt"
    assert node.params["aggregate"] == "inpaint"
    assert _modules("inference-server", checkpoint="ckpt") == ["hato_policy.inference_server"]
    assert _modules("deploy", record=True, **o)[-1] == "hato.recording.recorder_node"


def test_deploy_roles_need_a_checkpoint():
    with pytest.raises(ValueError, match="needs a checkpoint"):
        roles.build("deploy", roles.RoleOptions())
    with pytest.raises(ValueError, match="needs a checkpoint"):
        roles.build("inference-server", roles.RoleOptions())
    with pytest.raises(ValueError, match="server must be one of"):
        roles.build("deploy", roles.RoleOptions(checkpoint="c", server="cloud"))
    out = subprocess.run([sys.executable, "-m", "hato.cli.main", "up", "inference-server",
                          "--checkpoint", "runs/x", "--list"],
                         capture_output=True, text=True, check=True).stdout
    assert "hato_policy.inference_server" in out and "checkpoint:=runs/x" in out


def test_lockstep_clock_reaches_the_bridge_and_every_controller():
    nodes = {n.name: n for n in roles.build("record", roles.RoleOptions(clock="lockstep"))}
    assert nodes["sim_bridge"].params["clock"] == "lockstep"
    for name in ("quest_reader", "left_arm_ik_controller", "right_hand_controller"):
        assert nodes[name].params["lockstep"] is True
        assert nodes[name].params["use_sim_time"] is True
    assert nodes["recorder"].params["use_sim_time"] is True
    assert "lockstep" not in nodes["recorder"].params  # it listens, it does not answer ticks
    fast = {n.name: n for n in roles.build("teleop", roles.RoleOptions(real_time=False))}
    assert "lockstep" not in fast["quest_reader"].params and "clock" not in fast["sim_bridge"].params
    with pytest.raises(ValueError, match="lockstep clock needs the scripted source"):
        roles.build("teleop", roles.RoleOptions(clock="lockstep", source="replay"))


def test_lockstep_deploy_puts_the_policy_node_on_the_ticks():
    nodes = {n.name: n for n in roles.build("deploy", roles.RoleOptions(
        checkpoint="c", clock="lockstep"))}
    assert nodes["sim_bridge"].params["clock"] == "lockstep"
    assert nodes["policy_node"].params["lockstep"] is True
    assert nodes["policy_node"].params["use_sim_time"] is True
    assert nodes["inference_server"].params["seed_by_step"] is True
    real = {n.name: n for n in roles.build("deploy", roles.RoleOptions(checkpoint="c"))}
    assert "lockstep" not in real["policy_node"].params
    assert "seed_by_step" not in real["inference_server"].params


def test_hato_up_gives_the_inference_server_time_to_finish_a_prediction():
    import inspect

    from hato_policy.serving import InferenceWorker

    spec = roles.build("inference-server", roles.RoleOptions(checkpoint="ckpt"))[0]
    worker_wait = inspect.signature(InferenceWorker.stop).parameters["timeout"].default
    assert spec.stop_grace_s > worker_wait + 5.0  # the wait, then the node's own shutdown


def test_the_thumb_model_reaches_the_sim_and_the_scripted_operator():
    """The sim's hands and the scripted operator's grasps must agree on the thumb model."""
    specs = {s.name: s for s in roles.build("teleop", roles.RoleOptions(thumb="psyonic"))}
    assert specs["sim_bridge"].params["thumb"] == "psyonic"
    assert specs["quest_reader"].params["thumb"] == "psyonic"
    oculus = {s.name: s for s in roles.build("teleop", roles.RoleOptions(
        source="oculus", clock="real_time"))}
    assert "thumb" not in oculus["quest_reader"].params  # a person needs no tuned grasps



def test_hato_up_passes_the_thumb_to_the_sim_and_the_operator(capsys):
    from hato.cli.main import main

    assert main(["up", "teleop", "--task", "wine_pouring", "--thumb", "psyonic", "--list"]) == 0
    listed = capsys.readouterr().out
    assert listed.count("thumb:=psyonic") == 2  # sim_bridge and quest_reader
