"""The teleop nodes in separate processes: the scripted operator drives the simulated rig
through quest_reader -> arm_ik_controller / hand_controller -> sim_bridge, and a fake adb feeds
the quest_reader's oculus source."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from hato import topics

pytestmark = [pytest.mark.graph, pytest.mark.slow]


@pytest.mark.parametrize("task,init,thumb", [("slippery_handover", "default", "ability"),
                                             ("block_stacking", "default", "ability"),
                                             ("block_stacking", "rare", "ability"),
                                             ("steak_serving", "default", "ability"),
                                             ("wine_pouring", "default", "psyonic")])
def test_scripted_operator_completes_the_task_through_the_graph(graph_domain, tmp_path, task,
                                                                 init, thumb):
    from hato_teleop.graph_episode import run
    from hato_teleop.plans import episode_time

    # Seed 0 of each task here, on the lockstep clock (the same episode however busy the machine
    # is); bench/teleop_scripted.py runs 20 seeds per task the same way. The episode stops at
    # success; its time limit is the task's.
    ep = run(task, 0, max_sim_time=episode_time(task), wall_timeout=7.0 * episode_time(task),
             log_dir=str(tmp_path), clock="lockstep", init=init, thumb=thumb)
    logs = {p.name: p.read_text()[-800:] for p in tmp_path.iterdir()}
    assert ep.status_messages > 0, logs
    assert ep.pickup, logs
    assert ep.success, logs
    # The operator's phases are in its log on the lockstep clock too (what a failure is read by).
    assert " phase reach;" in (tmp_path / "quest_reader.log").read_text(), logs


def test_an_episode_cut_by_the_wall_clock_has_no_outcome(graph_domain):
    from hato_teleop.graph_episode import EpisodeTimeout, run

    # 22 s of simulated time cannot pass in 1 s of wall time: the episode is reported as cut
    # short, not as a failure of the operator
    with pytest.raises(EpisodeTimeout, match="no outcome"):
        run("slippery_handover", 0, max_sim_time=22.0, wall_timeout=1.0, clock="lockstep")


FAKE_ADB = textwrap.dedent('''\
    #!{python}
    """Stands in for adb: `adb [-s dev] logcat -T 0` prints oculus_reader lines, some broken."""
    import sys, time
    args = sys.argv[1:]
    if args[:1] == ["connect"]:
        sys.exit(0)
    pose = "1 0 0 {{x:.4f}} 0 1 0 -0.35 0 0 1 -0.3 0 0 0 1"
    for i in range(100000):
        x = 0.001 * (i % 200)
        if i % 10 == 3:
            line = "12-13 12:00:01.000  42  43 I wE9ryARX: r:1 2 3&R"  # broken
        elif i % 10 == 5:
            line = "12-13 12:00:01.000  10  11 D Other: unrelated"
        else:
            line = ("12-13 12:00:01.000  42  43 I wE9ryARX: r:" + pose.format(x=x) +
                    "|l:" + pose.format(x=-x) + "&R,RTr,rightTrig 0.9,rightGrip 0.5,"
                    "rightJS 0.1 -0.2,L,leftTrig 0.0,leftGrip 0.25,leftJS 0 0")
        print(line, flush=True)
        time.sleep(1 / 500)
''')


def test_quest_reader_oculus_source_with_a_fake_adb(graph_context, tmp_path):
    from hato import graph
    from hato.graph.msgs import get_message

    adb = tmp_path / "adb"
    adb.write_text(FAKE_ADB.format(python=sys.executable))
    adb.chmod(adb.stat().st_mode | stat.S_IEXEC)
    proc = subprocess.Popen([sys.executable, "-m", "hato_teleop.quest_reader", "--ros-args",
                             "-p", "source:=oculus", "-p", f"adb_path:={adb}"],
                            env=dict(os.environ), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    PoseStamped = get_message("geometry_msgs/msg/PoseStamped")
    ControllerInput = get_message("hato_msgs/msg/ControllerInput")
    poses, inputs = [], []
    node = graph.Node("fake_adb_listener")
    node.create_subscription(PoseStamped, topics.quest_pose("right"), poses.append,
                             graph.topic_qos(topics.quest_pose("right")))
    node.create_subscription(ControllerInput, topics.quest_input("left"), inputs.append,
                             graph.topic_qos(topics.quest_input("left")))
    ex = graph.executors.SingleThreadedExecutor()
    ex.add_node(node)
    try:
        t_end = time.monotonic() + 40.0
        while time.monotonic() < t_end and (len(poses) < 120 or len(inputs) < 60):
            ex.spin_once(timeout_sec=0.1)
        t0, n0 = time.monotonic(), len(poses)
        while time.monotonic() - t0 < 1.0:
            ex.spin_once(timeout_sec=0.05)
        rate = (len(poses) - n0) / (time.monotonic() - t0)
    finally:
        proc.terminate()
        out = proc.communicate(timeout=10)[0]
        ex.shutdown()
        node.destroy_node()
    assert len(poses) >= 120, out
    assert rate >= 60.0, f"only {rate:.0f} Hz"
    p = poses[-1].pose.position
    assert abs(p.y + 0.35) < 1e-6 and abs(p.z + 0.3) < 1e-6 and 0.0 <= p.x <= 0.2
    assert poses[-1].header.frame_id == "quest"
    left = inputs[-1]
    assert left.grip == pytest.approx(0.25) and left.trigger == 0.0
    assert np.allclose(np.asarray(left.thumbstick), [0.0, 0.0])
    assert "malformed" in out  # the broken lines were counted and reported, not fatal


def test_bad_parameter_is_a_clear_error(graph_domain):
    r = subprocess.run([sys.executable, "-m", "hato_teleop.arm_ik_controller", "--ros-args",
                        "-p", "mode:=joint"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "mode" in r.stderr and "ik" in r.stderr
