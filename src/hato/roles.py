"""Roles: which nodes ``hato up <role>`` starts, with which parameters.

A role is a short table of :class:`NodeSpec` rows built from the role options (driver, task,
source, ...). ``driver`` swaps the rig: ``sim`` is the MuJoCo sim bridge, ``hw`` the UR5e,
Ability Hand and RealSense drivers; nothing else in a role changes with it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hato.rig import CAMERAS, SIDES
from hato.robot import ability_hand

# How long ``hato up`` waits after SIGTERM before it kills a node: a few seconds for most, long
# for the recorder, which finishes the open bag (a compression backlog on a busy machine can
# take minutes) and would otherwise leave an incomplete episode.
STOP_GRACE_S = 4.0
RECORDER_STOP_GRACE_S = 300.0
# The inference server lets a prediction in progress finish (its worker waits up to 5 s, seconds
# for one prediction on a busy CPU) before it closes.
SERVER_STOP_GRACE_S = 15.0


@dataclass(frozen=True)
class NodeSpec:
    name: str  # node name (unique in the role)
    module: str  # python module with main(args=None)
    params: dict[str, Any] = field(default_factory=dict)
    stop_grace_s: float = STOP_GRACE_S  # SIGTERM -> SIGKILL delay in ``hato up``

    def command(self, python: str, params_file: str | None = None,
                extra: dict[str, Any] | None = None) -> list[str]:
        cmd = [python, "-m", self.module, "--ros-args", "-r", f"__node:={self.name}"]
        if params_file:
            cmd += ["--params-file", params_file]
        for key, value in {**self.params, **(extra or {})}.items():
            cmd += ["-p", f"{key}:={_yaml_value(value)}"]
        return cmd

    def program(self, python: str, params_file: str | None = None,
                extra: dict[str, Any] | None = None) -> list[str]:
        """:meth:`command` run through :mod:`hato.node_program`, which stops cleanly on SIGTERM
        from its first instant: what a launcher starts (with :func:`hato.stop_signals.popen_held`)."""
        cmd = self.command(python, params_file, extra)
        return [cmd[0], "-m", "hato.node_program", *cmd[2:]]


def _yaml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_yaml_value(v) for v in value) + "]"
    if isinstance(value, str):
        return value if value and not any(c in value for c in " :#,[]{}") else f"'{value}'"
    return repr(value)


@dataclass
class RoleOptions:
    driver: str = "sim"  # sim | hw
    task: str = "slippery_handover"
    seed: int = 0
    init: str = "default"
    thumb: str = ability_hand.RIG_THUMB  # the sim hands' thumb model (ability_hand.THUMB_MODELS)
    source: str = "scripted"  # quest_reader source: oculus | scripted | replay
    real_time: bool = True
    clock: str = ""  # sim clock: real_time | fast | lockstep; empty: from real_time
    cameras: bool = True
    record: bool = False
    output_dir: str = "data/bags"
    checkpoint: str = ""
    server: str = "local"  # local | remote | none (the model in the policy node, synchronous)
    aggregate: str = "auto"  # the checkpoint's mode (hato_policy.ensemble.execution_mode)
    device: str = "auto"
    # lockstep only: each chunk used this many control steps after its observation, or a delay
    # drawn per chunk from latency_samples (steps; a measured distribution)
    latency_steps: int = 1
    latency_samples: tuple[int, ...] = ()
    blend_steps: int = -1  # the policy node's chunk blending (steps; -1: the node's default)
    sampler: str = ""  # the server's denoising sampler (empty: the checkpoint's)
    inference_steps: int = 0  # the server's denoising steps (0: the checkpoint's)
    view: bool = False  # add the browser viewer
    view_port: int = 9090
    view_grpc_port: int = 9876


DRIVERS = ("sim", "hw")
SERVERS = ("local", "remote", "none")


def rig_nodes(o: RoleOptions) -> list[NodeSpec]:
    """The rig: the simulation, or the hardware drivers. Both speak the same topics."""
    if o.driver == "sim":
        return [NodeSpec("sim_bridge", "hato_sim.sim_bridge",
                         {"task": o.task, "seed": o.seed, "init": o.init, "thumb": o.thumb,
                          "real_time": o.real_time, "cameras": o.cameras,
                          **({"clock": o.clock} if o.clock else {})})]
    if o.driver == "hw":
        nodes = []
        for side in SIDES:
            nodes.append(NodeSpec(f"{side}_ur5e_driver", "hato_drivers.ur5e_driver", {"side": side}))
            nodes.append(NodeSpec(f"{side}_hand_driver", "hato_drivers.ability_hand_driver",
                                  {"side": side}))
        for cam in CAMERAS:
            nodes.append(NodeSpec(f"{cam}_camera", "hato_drivers.realsense_camera", {"camera": cam}))
        return nodes
    raise ValueError(f"driver must be one of {DRIVERS}, got {o.driver!r}")


def clock_of(o: RoleOptions) -> str:
    """The sim clock a role runs on (real_time on hardware)."""
    if o.driver != "sim":
        return "real_time"
    return o.clock or ("real_time" if o.real_time else "fast")


def _time(o: RoleOptions) -> dict[str, Any]:
    """Nodes follow the simulation's /clock when it is not locked to the wall clock."""
    return {"use_sim_time": True} if clock_of(o) != "real_time" else {}


def _lockstep(o: RoleOptions) -> dict[str, Any]:
    """Controllers answer every tick of the lockstep clock."""
    return {"lockstep": True} if clock_of(o) == "lockstep" else {}


def teleop_nodes(o: RoleOptions) -> list[NodeSpec]:
    if o.source == "scripted" and o.driver != "sim":
        raise ValueError("the scripted operator reads the simulation's object poses: use it with "
                         "driver 'sim' (on hardware use source 'oculus' or 'replay')")
    if clock_of(o) == "lockstep" and o.source != "scripted":
        raise ValueError("the lockstep clock needs the scripted source (a person or a replay "
                         "cannot wait for the simulation)")
    nodes = [NodeSpec("quest_reader", "hato_teleop.quest_reader",
                      {"source": o.source, "task": o.task, "seed": o.seed,
                       **({"thumb": o.thumb} if o.source == "scripted" else {}), **_time(o),
                       **_lockstep(o)})]
    for side in SIDES:
        nodes.append(NodeSpec(f"{side}_arm_ik_controller", "hato_teleop.arm_ik_controller",
                              {"side": side, **_time(o), **_lockstep(o)}))
        nodes.append(NodeSpec(f"{side}_hand_controller", "hato_teleop.hand_controller",
                              {"side": side, **_time(o), **_lockstep(o)}))
    return nodes


def recorder_nodes(o: RoleOptions) -> list[NodeSpec]:
    return [NodeSpec("recorder", "hato.recording.recorder_node",
                     {"output_dir": o.output_dir, **_time(o)},
                     stop_grace_s=RECORDER_STOP_GRACE_S)]


def _need_checkpoint(o: RoleOptions, role: str) -> None:
    if not o.checkpoint:
        raise ValueError(f"the {role} role needs a checkpoint (--checkpoint DIR)")


def server_nodes(o: RoleOptions) -> list[NodeSpec]:
    _need_checkpoint(o, "inference-server")
    seeded = {"seed_by_step": True} if clock_of(o) == "lockstep" else {}
    return [NodeSpec("inference_server", "hato_policy.inference_server",
                     {"checkpoint": o.checkpoint, "device": o.device, **_time(o), **seeded,
                      **_sampling(o)}, stop_grace_s=SERVER_STOP_GRACE_S)]


def _sampling(o: RoleOptions) -> dict[str, Any]:
    """The denoising sampler and step count, where they override the checkpoint's."""
    if o.inference_steps < 0:
        raise ValueError(f"inference_steps must be >= 0 (0: the checkpoint's), got "
                         f"{o.inference_steps}")
    return {**({"sampler": o.sampler} if o.sampler else {}),
            **({"inference_steps": o.inference_steps} if o.inference_steps else {})}


def _latency(o: RoleOptions) -> dict[str, Any]:
    """The modelled inference delay of the lockstep clock (refused on any other clock)."""
    if o.latency_steps == 1 and not o.latency_samples:
        return {}
    if clock_of(o) != "lockstep":
        raise ValueError("a modelled inference delay (latency steps or samples) needs the "
                         f"lockstep clock; this role runs on {clock_of(o)}")
    if o.latency_steps < 1 or any(d < 1 for d in o.latency_samples):
        raise ValueError("lockstep delays are at least 1 control step, got "
                         f"{o.latency_steps} / {list(o.latency_samples)}")
    if o.latency_samples:
        return {"lockstep_latency_samples": [int(d) for d in o.latency_samples]}
    return {"lockstep_latency_steps": int(o.latency_steps)}


def policy_nodes(o: RoleOptions) -> list[NodeSpec]:
    """The robot side of a deployed policy; with server 'none' the model runs in it."""
    if o.server not in SERVERS:
        raise ValueError(f"server must be one of {SERVERS}, got {o.server!r}")
    params: dict[str, Any] = {"aggregate": o.aggregate, **_time(o), **_lockstep(o),
                              **_latency(o)}
    if o.blend_steps >= 0:
        params["blend_steps"] = int(o.blend_steps)
    if o.server == "none":
        _need_checkpoint(o, "deploy")
        if _latency(o):
            raise ValueError("a modelled lockstep delay needs the inference server (the "
                             "synchronous policy node answers every step at once)")
        params.update(mode="sync", checkpoint=o.checkpoint, device=o.device)
    return [NodeSpec("policy_node", "hato_policy.policy_node", params)]


def viewer_nodes(o: RoleOptions) -> list[NodeSpec]:
    """The browser viewer: its own process, best-effort subscriptions only."""
    return [NodeSpec("viewer", "hato.viewer.viewer_node",
                     {"web_port": o.view_port, "grpc_port": o.view_grpc_port})]


def _sim(o: RoleOptions) -> list[NodeSpec]:
    if o.driver != "sim":
        raise ValueError("the sim role runs the simulation; use driver 'sim'")
    return rig_nodes(o)


def _teleop(o: RoleOptions) -> list[NodeSpec]:
    return rig_nodes(o) + teleop_nodes(o) + (recorder_nodes(o) if o.record else [])


def _record(o: RoleOptions) -> list[NodeSpec]:
    return rig_nodes(o) + teleop_nodes(o) + recorder_nodes(o)


def _deploy(o: RoleOptions) -> list[NodeSpec]:
    if o.server != "remote":
        _need_checkpoint(o, "deploy")
    server = server_nodes(o) if o.server == "local" else []
    return (rig_nodes(o) + server + policy_nodes(o)
            + (recorder_nodes(o) if o.record else []))


def _inference_server(o: RoleOptions) -> list[NodeSpec]:
    return server_nodes(o)


ROLES = {
    "sim": (_sim, "the MuJoCo twin of the rig alone (sim bridge)"),
    "teleop": (_teleop, "rig + Quest reader + IK arm controllers + hand controllers"),
    "record": (_record, "teleop + the recorder (one rosbag2 per episode)"),
    "deploy": (_deploy, "rig + inference server (unless --server remote) + policy node"),
    "inference-server": (_inference_server, "the inference server alone (GPU when present)"),
}


def build(role: str, options: RoleOptions) -> list[NodeSpec]:
    try:
        factory, _doc = ROLES[role]
    except KeyError:
        raise ValueError(f"unknown role {role!r}; roles: {', '.join(ROLES)}") from None
    nodes = factory(options)
    if options.view:
        nodes += viewer_nodes(options)
    names = [n.name for n in nodes]
    if len(set(names)) != len(names):
        raise ValueError(f"role {role!r} has duplicate node names: {names}")
    return nodes
