"""The policy node and the inference server on the graph with the sim bridge, in one process,
with a deterministic stand-in for the model (the end-to-end test with a trained checkpoint, in
separate processes, is in test_deploy_e2e.py)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from hato_drivers.diagnostics import level_of

from hato import rig, topics
from hato.graph import Parameter, executors
from hato.graph.msgs import get_message

pytestmark = pytest.mark.graph
SL = rig.action_slices()


class DriftRunner:
    """Moves every arm's wrist_3 by +0.02 rad per step from the observed joints; hands to 0.3."""

    horizon, action_dim = 16, 24
    obs_fields = ["eef_pose", "hand_joints", "touch", "arm_joints", "rgb_head"]
    image_size = (24, 32)
    control_rate_hz = 10.0
    train_seeds: list[int] = []
    task = None

    def __init__(self, delay: float = 0.05, bad_every: int = 0, prefix_steps: int = 0):
        self.delay, self.bad_every, self.calls, self.prefixes = delay, bad_every, 0, []
        self.prefix_steps = prefix_steps  # > 0: a checkpoint trained with a committed prefix

    def predict(self, obs, prefix=None, seed=None):
        assert obs["rgb_head"].shape == (24, 32, 3)
        self.calls += 1
        time.sleep(self.delay)
        out = np.zeros((self.horizon, self.action_dim), np.float32)
        for s, arm in zip(rig.SIDES, (obs["arm_joints"][:6], obs["arm_joints"][6:]), strict=True):
            out[:, SL[f"{s}_arm"]] = arm
            out[:, SL[f"{s}_arm"].start + 5] += 0.02 * np.arange(1, self.horizon + 1)
            out[:, SL[f"{s}_hand"]] = 0.3
        if self.bad_every and self.calls % self.bad_every == 0:
            out[3, 2] = np.nan
        if prefix is not None:
            self.prefixes.append(len(prefix))
            out[: len(prefix)] = prefix
        return out

    def warmup(self):
        pass


def _graph(runner, aggregate, server_timeout=1.0):
    from hato_policy.inference_server import InferenceServer
    from hato_policy.policy_node import PolicyNode
    from hato_sim.sim_bridge import SimBridge

    sim = SimBridge(parameter_overrides=[
        Parameter("task", value="slippery_handover"), Parameter("seed", value=3),
        Parameter("camera_height", value=48), Parameter("camera_width", value=64),
        Parameter("camera_names", value=["head"]), Parameter("publish_depth", value=False)])
    server = (InferenceServer(runner=runner, parameter_overrides=[Parameter("nice", value=0)])
              if runner is not None else None)
    policy = PolicyNode(parameter_overrides=[Parameter("aggregate", value=aggregate),
                                             Parameter("server_timeout", value=server_timeout)])
    return sim, server, policy


def _spin(ex, pred, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.01)
        if pred():
            return True
    return False


@pytest.mark.parametrize("aggregate, prefix_steps, mode", [
    ("mean", 0, "mean"), ("inpaint", 0, "inpaint"),
    ("auto", 0, "mean"), ("auto", 10, "inpaint")])  # auto: the server's checkpoint says
def test_chunks_become_checked_commands_that_move_the_simulated_arms(graph_context, aggregate,
                                                                      prefix_steps, mode):
    from hato_policy.control import EXECUTING

    runner = DriftRunner(bad_every=4, prefix_steps=prefix_steps)
    sim, server, policy = _graph(runner, aggregate)
    probe = get_message("sensor_msgs/msg/JointState")
    got = {"cmd": [], "action": []}
    watch = sim  # any node can host the probe subscriptions
    watch.create_subscription(probe, topics.arm_joint_command("left"), got["cmd"].append, 10)
    watch.create_subscription(get_message("std_msgs/msg/Float64MultiArray"),
                              topics.POLICY_ACTION, got["action"].append, 10)
    ex = executors.SingleThreadedExecutor()  # the renderer stays on its thread
    for n in (sim, server, policy):
        ex.add_node(n)
    try:
        q0 = sim.sim.arm_q("left").copy()
        assert _spin(ex, lambda: policy.state == EXECUTING and len(got["action"]) >= 15, 40.0), \
            (policy.state, len(got["action"]), server.slot.received)
        q1 = sim.sim.arm_q("left")
    finally:
        ex.shutdown()
        server.close()
        for n in (policy, server, sim):
            n.destroy_node()
        sim.close()
    assert q1[5] - q0[5] > 0.05, (q0, q1)  # wrist_3 followed the policy
    assert np.abs(q1[:5] - q0[:5]).max() < 0.05
    assert len(got["cmd"]) > 2 * len(got["action"])  # commands stream faster than the steps
    c = policy.core.counters
    assert c.refused >= 1 and "non-finite" in c.last_refusal  # every 4th chunk had a NaN
    assert c.holds >= 1  # it held before the first chunk
    a = np.array([m.data for m in got["action"]])
    assert np.all(np.isfinite(a))
    assert np.abs(np.diff(a[:, SL["left_arm"]], axis=0)).max() <= 1.5 * 0.1 + 1e-6
    assert policy.core.aggregate == mode
    if mode == "inpaint":
        assert runner.prefixes and max(runner.prefixes) >= 1
    else:
        assert not runner.prefixes


def test_without_a_server_the_rig_holds_and_says_so(graph_context):
    from hato_policy.control import WAITING

    sim, _server, policy = _graph(None, "mean", server_timeout=0.3)
    got = []
    sim.create_subscription(get_message("diagnostic_msgs/msg/DiagnosticStatus"),
                            topics.POLICY_STATUS, got.append, 10)
    ex = executors.SingleThreadedExecutor()  # the renderer stays on its thread
    for n in (sim, policy):
        ex.add_node(n)
    try:
        q0 = sim.sim.arm_q("right").copy()
        assert _spin(ex, lambda: policy.core.step >= 10, 20.0)
        q1 = sim.sim.arm_q("right")
    finally:
        ex.shutdown()
        for n in (policy, sim):
            n.destroy_node()
        sim.close()
    assert policy.core.counters.chunks == 0
    assert np.abs(q1 - q0).max() < 0.02  # still where it was
    # no server status: no observation can be built, so no state; the node says why
    assert got and all(level_of(m) >= 1 for m in got)
    assert policy.state in (WAITING, "no rig state", "starting")


def test_sync_mode_runs_the_model_in_the_policy_node(graph_context):
    from hato_policy.control import EXECUTING
    from hato_policy.policy_node import PolicyNode
    from hato_sim.sim_bridge import SimBridge

    runner = DriftRunner(delay=0.0)
    sim = SimBridge(parameter_overrides=[
        Parameter("task", value="slippery_handover"), Parameter("camera_height", value=48),
        Parameter("camera_width", value=64), Parameter("camera_names", value=["head"]),
        Parameter("publish_depth", value=False)])
    policy = PolicyNode(runner=runner, parameter_overrides=[Parameter("mode", value="sync"),
                                                            Parameter("aggregate", value="exp")])
    ex = executors.SingleThreadedExecutor()
    for n in (sim, policy):
        ex.add_node(n)
    try:
        q0 = sim.sim.arm_q("right").copy()
        assert _spin(ex, lambda: policy.state == EXECUTING and policy.core.step >= 12, 30.0)
        q1 = sim.sim.arm_q("right")
    finally:
        ex.shutdown()
        for n in (policy, sim):
            n.destroy_node()
        sim.close()
    assert runner.calls >= 10  # once per step
    assert q1[5] - q0[5] > 0.05


class SeededRunner(DriftRunner):
    """DriftRunner plus noise drawn from the seed the server passes (the observation's step)."""

    def predict(self, obs, prefix=None, seed=None):
        out = super().predict(obs, prefix, seed)
        assert seed is not None, "the server must seed every prediction (seed_by_step)"
        return out + np.random.default_rng(seed).normal(0.0, 0.01, out.shape).astype(out.dtype)


def _lockstep_run(steps: int, uses: list[tuple[int, int]] | None = None,
                  runner: DriftRunner | None = None, reset_after: int | None = None,
                  **policy_params) -> tuple[list[np.ndarray], int]:
    """Run the deploy graph on the lockstep clock for ``steps`` control steps; ``uses`` gets
    (observed step, step it is used at) of every chunk the policy node's core takes. With
    ``reset_after``, the sim starts seed 5 again once that many steps ran, and the actions are
    the new episode's."""
    from hato_policy.inference_server import InferenceServer
    from hato_policy.policy_node import PolicyNode
    from hato_sim.sim_bridge import SimBridge

    sim = SimBridge(parameter_overrides=[
        Parameter("task", value="slippery_handover"), Parameter("seed", value=5),
        Parameter("clock", value="lockstep"), Parameter("camera_height", value=48),
        Parameter("camera_width", value=64), Parameter("camera_names", value=["head"]),
        Parameter("publish_depth", value=False)])
    server = InferenceServer(runner=runner or DriftRunner(delay=0.0), parameter_overrides=[
        Parameter("seed_by_step", value=True), Parameter("nice", value=0)])
    policy = PolicyNode(parameter_overrides=[
        Parameter("lockstep", value=True), Parameter("use_sim_time", value=True),
        Parameter("aggregate", value="mean"),
        *(Parameter(k, value=v) for k, v in policy_params.items())])
    if uses is not None:
        take = policy.core.on_chunk

        def on_chunk(start, actions, now):
            uses.append((start, policy.core.step + 1))
            return take(start, actions, now)

        policy.core.on_chunk = on_chunk
    actions: list[np.ndarray] = []

    def on_action(m) -> None:  # with reset_after, the actions of the steps after the reset
        if reset_after is None or policy.core.step >= policy.core.episode_start > 0:
            actions.append(np.array(m.data))

    sim.create_subscription(get_message("std_msgs/msg/Float64MultiArray"), topics.POLICY_ACTION,
                            on_action, 50)
    ex = executors.SingleThreadedExecutor()
    for n in (sim, server, policy):
        ex.add_node(n)
    try:
        if reset_after is not None:
            SimReset = get_message(topics.spec(topics.SIM_RESET).type)
            pub = sim.create_publisher(SimReset, topics.SIM_RESET, 10)
            assert _spin(ex, lambda: policy.core.step >= reset_after, 60.0), policy.state
            pub.publish(SimReset(task="slippery_handover", seed=5, init="default"))
        assert _spin(ex, lambda: len(actions) >= steps, 60.0), (len(actions), policy.state)
        ticks = sim.ticks
    finally:
        ex.shutdown()
        server.close()
        for n in (policy, server, sim):
            n.destroy_node()
        sim.close()
    return actions[:steps], ticks


def test_lockstep_deploy_is_deterministic(graph_context):
    a, ticks = _lockstep_run(25)
    b, _ = _lockstep_run(25)
    assert ticks >= 10 * 20  # the sim advanced one tick per answer, ten per control step
    moving = np.abs(np.diff(np.array(a)[:, SL["left_arm"].start + 5])).max()
    assert moving > 0.01  # the policy moved the wrist
    np.testing.assert_array_equal(np.array(a), np.array(b))


def test_a_lockstep_episode_repeats_however_long_the_graph_ran_before_it(graph_context):
    """The same seed, started after 4 or after 9 steps of another episode, gives the same
    actions: chunks are seeded by the episode's own steps, the sim runs on the episode's clock."""
    runs = [_lockstep_run(20, runner=SeededRunner(delay=0.0), reset_after=k)[0] for k in (4, 9)]
    assert len(runs[0]) == len(runs[1]) == 20
    moving = np.abs(np.diff(np.array(runs[0])[:, SL["left_arm"].start + 5])).max()
    assert moving > 0.01  # the policy moved the wrist in the new episode
    np.testing.assert_array_equal(np.array(runs[0]), np.array(runs[1]))


def test_a_lockstep_tick_waits_for_the_task_status_of_its_episode(graph_context):
    """A reset's first tick can reach the policy node before the reset's task status (two DDS
    writers, not ordered): the tick is answered only once that status is in, as the first step
    of the new episode, and the readings the tick brought survive the episode change."""
    from hato_policy.control import EPISODE_STEPS
    from hato_policy.policy_node import STATE_TOPICS, PolicyNode, TaskStatus

    from hato.graph import convert

    def status(episode: int, t_ns: int):
        m = TaskStatus(task="slippery_handover", seed=5, episode=episode)
        m.header.stamp = convert.ns_to_stamp(t_ns)
        return m

    policy = PolicyNode(parameter_overrides=[Parameter("lockstep", value=True),
                                             Parameter("use_sim_time", value=True)])
    try:
        first, reset = 1_000_000_000, 1_200_000_000
        policy.on_task_status(status(1, first))
        for t in STATE_TOPICS:
            policy.gate.feed(t, first)
        assert policy.gate.answered == first
        policy.readings.set("left_arm_joints", np.zeros(6), reset * 1e-9)  # the reset's tick
        policy.readings.set("right_arm_joints", np.zeros(6), first * 1e-9)  # the episode before
        for t in STATE_TOPICS:
            policy.gate.feed(t, reset)
        assert policy.gate.answered == first  # the state alone does not answer it
        policy.on_task_status(status(2, reset))
        assert policy.gate.answered == reset
        assert policy.core.episode_start == EPISODE_STEPS == policy.core.step
        assert policy.readings.get("left_arm_joints") is not None
        assert policy.readings.get("right_arm_joints") is None
    finally:
        policy.destroy_node()


@pytest.mark.parametrize("delay", [1, 3])
def test_the_delayed_lockstep_clock_uses_each_chunk_exactly_d_steps_late(graph_context, delay):
    uses: list[tuple[int, int]] = []
    actions, _ = _lockstep_run(24, uses, lockstep_latency_steps=delay)
    assert len(actions) == 24 and len(uses) >= 24 // delay - 2, uses
    assert {used - start for start, used in uses} == {delay}, uses
    starts = [start for start, _ in uses]
    # one observation in flight: the next goes at the step its predecessor's chunk is used
    assert set(np.diff(starts)) == {delay}, starts


def test_sampled_lockstep_delays_come_from_the_samples_and_repeat(graph_context):
    runs = []
    for _ in range(2):
        uses: list[tuple[int, int]] = []
        _lockstep_run(30, uses, lockstep_latency_samples=[2, 4])
        runs.append(uses)
    delays = [used - start for start, used in runs[0]]
    assert set(delays) == {2, 4}, delays  # both drawn, nothing else
    assert runs[0] == runs[1]  # seeded by the episode's seed and the step


class LoweringRunner(DriftRunner):
    """DriftRunner that also lowers the left arm's shoulder by 0.02 rad per step (the tool goes
    down about 1.4 cm per step from the reset pose)."""

    def predict(self, obs, prefix=None, seed=None):
        out = super().predict(obs, prefix, seed)
        j = SL["left_arm"].start + 1
        out[:, j] = obs["arm_joints"][1] - 0.02 * np.arange(1, self.horizon + 1)
        return out


def test_the_policy_node_keeps_the_tool_inside_its_safety_box(graph_context):
    from hato_policy.inference_server import status_values
    from hato_policy.policy_node import PolicyNode
    from hato_sim.sim_bridge import SimBridge

    from hato.robot.ik import ArmIK

    fk = ArmIK("left").fk
    sim = SimBridge(parameter_overrides=[
        Parameter("task", value="slippery_handover"), Parameter("camera_height", value=48),
        Parameter("camera_width", value=64), Parameter("camera_names", value=["head"]),
        Parameter("publish_depth", value=False)])
    p0 = fk(sim.sim.arm_q("left"))[:3, 3]
    floor = p0[2] - 0.01
    box = [float(v) for v in (*(p0[:2] - 1.0), floor, *(p0 + 1.0))]
    policy = PolicyNode(runner=LoweringRunner(delay=0.0), parameter_overrides=[
        Parameter("mode", value="sync"), Parameter("aggregate", value="latest"),
        Parameter("left_safety_box", value=box)])
    status, commanded = [], []
    sim.create_subscription(get_message("diagnostic_msgs/msg/DiagnosticStatus"),
                            topics.POLICY_STATUS, lambda m: status.append(status_values(m)), 10)
    sim.create_subscription(get_message("sensor_msgs/msg/JointState"),
                            topics.arm_joint_command("left"),
                            lambda m: commanded.append(fk(np.array(m.position))[2, 3]), 50)
    ex = executors.SingleThreadedExecutor()
    for n in (sim, policy):
        ex.add_node(n)
    lowest = np.inf

    def clipped_and_reported() -> bool:
        nonlocal lowest
        lowest = min(lowest, fk(sim.sim.arm_q("left"))[2, 3])
        return any(int(s["box_clipped"]) >= 5 for s in status)

    try:
        assert _spin(ex, clipped_and_reported, 40.0), (policy.state, policy.core.guard.box_clipped)
    finally:
        ex.shutdown()
        for n in (policy, sim):
            n.destroy_node()
        sim.close()
    assert policy.core.guard.boxes["left"].lower[2] == pytest.approx(floor)
    assert "right" not in policy.core.guard.boxes
    assert min(commanded) > floor - 1e-4  # every target sent kept the tool above the floor
    assert min(commanded) < floor + 0.002  # and it went down to it
    assert lowest > floor - 0.01  # the simulated arm followed (within its tracking error)
    assert "left arm" in policy.core.guard.last_box_event
