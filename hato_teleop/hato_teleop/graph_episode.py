"""One scripted teleop episode through the whole graph, every node in its own process.

Starts the ``teleop`` role of hato.roles with the sim as the rig and the scripted Quest source
(sim bridge, quest_reader, two arm_ik_controllers, two hand_controllers), watches
/sim/task_status and reports how the episode went. Used by the graph test and by
``bench/teleop_scripted.py``. The caller picks the DDS domain (ROS_DOMAIN_ID in the environment).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from hato import roles, topics
from hato.robot import ability_hand
from hato.stop_signals import popen_held


@dataclass
class GraphEpisode:
    task: str
    seed: int
    success: bool
    pickup: bool
    sim_time: float  # seconds of simulated episode time seen
    wall_time: float
    status_messages: int
    # arm joint positions seen, by state stamp (ns): left 6 then right 6 (with joints=True)
    joints: dict[int, np.ndarray] = field(default_factory=dict)


def node_commands(task: str, seed: int, real_time: bool = False, clock: str = "",
                  init: str = "default", thumb: str = ability_hand.RIG_THUMB
                  ) -> list[tuple[str, list[str]]]:
    """(name, argv) of every node of the scripted teleop role."""
    opts = roles.RoleOptions(driver="sim", task=task, seed=seed, init=init, thumb=thumb,
                             source="scripted", real_time=real_time, clock=clock, cameras=False)
    out = []
    for spec in roles.build("teleop", opts):  # cameras off: the operator needs no images
        out.append((spec.name, spec.program(sys.executable)))
    return out


class EpisodeTimeout(RuntimeError):
    """The wall-clock limit ran out before the episode ended: no outcome, not a failure."""


def run(task: str, seed: int, max_sim_time: float | None = None, wall_timeout: float | None = None,
        real_time: bool = False, log_dir: str | None = None, clock: str = "",
        init: str = "default", joints: bool = False,
        thumb: str = ability_hand.RIG_THUMB,
        backends: dict[str, str] | None = None) -> GraphEpisode:
    """Run one episode; the processes are always stopped before this returns. ``joints`` keeps
    the arm joint positions the sim published (for comparing runs). ``max_sim_time`` defaults to
    the task's episode time (hato_teleop.plans.episode_time). ``backends`` runs the named nodes
    on another graph backend (``{"sim_bridge": "cyclonedds"}``: a mixed graph)."""
    from hato import graph
    from hato_teleop.plans import episode_time

    if max_sim_time is None:
        max_sim_time = episode_time(task)
    if wall_timeout is None:  # a busy machine runs the lockstep graph several times slower
        wall_timeout = max(240.0, 10.0 * max_sim_time)
    from hato.graph.msgs import get_message

    TaskStatus = get_message("hato_msgs/msg/TaskStatus")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.setdefault("MUJOCO_GL", "egl")
    procs: list[subprocess.Popen] = []
    logs = []
    state = {"success": False, "pickup": False, "elapsed": 0.0, "n": 0}
    halves: dict[int, dict[str, np.ndarray]] = {}
    t0 = time.monotonic()
    node = None
    started_here = not graph.ok()
    try:
        for name, cmd in node_commands(task, seed, real_time, clock, init, thumb):
            out = subprocess.DEVNULL
            if log_dir:
                out = open(os.path.join(log_dir, f"{name}.log"), "w")  # noqa: SIM115
                logs.append(out)
            own_env = env
            if backends and name in backends:
                own_env = dict(env, HATO_GRAPH_BACKEND=backends[name])
            popen_held(cmd, keep=procs.append, env=own_env, stdout=out, stderr=subprocess.STDOUT)
        if started_here:
            graph.init(args=[])
        node = graph.Node(f"teleop_episode_watch_{os.getpid()}")

        def on_status(msg) -> None:
            if msg.task != task or int(msg.seed) != seed:
                return
            state["n"] += 1
            state["elapsed"] = float(msg.elapsed)
            state["pickup"] = state["pickup"] or bool(msg.pickup)
            state["success"] = state["success"] or bool(msg.success)

        node.create_subscription(TaskStatus, topics.SIM_TASK_STATUS, on_status,
                                 graph.topic_qos(topics.SIM_TASK_STATUS))
        if joints:
            from hato import lockstep

            def on_joints(side: str, msg) -> None:
                halves.setdefault(lockstep.stamp_ns(msg), {})[side] = np.array(msg.position)

            for side in ("left", "right"):
                node.create_subscription(
                    get_message("sensor_msgs/msg/JointState"), topics.arm_joint_states(side),
                    lambda m, s=side: on_joints(s, m), graph.topic_qos(topics.arm_joint_states(side)))
        ex = graph.executors.SingleThreadedExecutor()
        ex.add_node(node)
        while time.monotonic() - t0 < wall_timeout:
            ex.spin_once(timeout_sec=0.1)
            if state["success"] or state["elapsed"] >= max_sim_time:
                break
            dead = [p for p in procs if p.poll() is not None]
            if dead:
                raise RuntimeError(f"a teleop node exited early (status {dead[0].returncode}):"
                                   f" {' '.join(dead[0].args[:3])}")
        else:
            raise EpisodeTimeout(
                f"{task} seed {seed}: {state['elapsed']:.1f} s of {max_sim_time:g} s simulated "
                f"in {wall_timeout:g} s of wall time; no outcome (a busy machine?)")
        ex.shutdown()
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(10.0)
            except subprocess.TimeoutExpired:
                p.kill()
        for f in logs:
            f.close()
        if node is not None:
            node.destroy_node()
        if started_here and graph.ok():
            graph.shutdown()
    seen = {t: np.concatenate([h["left"], h["right"]]) for t, h in sorted(halves.items())
            if len(h) == 2} if joints else {}
    return GraphEpisode(task, seed, state["success"], state["pickup"], state["elapsed"],
                        time.monotonic() - t0, state["n"], seen)
