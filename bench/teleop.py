"""Teleop benchmark: IK speed and success against the authors' solver, and teleop latency.

1. IK: per arm, 1000 random reachable targets (FK of uniformly drawn joints), each solved from a
   seed within +-0.05 rad per joint of the solution -- more than one 100 Hz teleop step at the
   UR5e's top joint speed. Success = converged and within 1 mm and 0.01 rad (checked with the
   shared model's FK). The same targets and seeds go to dm_control's ``qpos_from_site_pose``
   on the same arm description twice: with the authors' settings (tolerance 1e-14, up to 400
   steps), and stopped at our tolerance (its stopping error is |pos err| + |rot err|, so
   1e-4 m + 1e-3 rad = 1.1e-3: it stops no later than ours would), so that the speed-up is not a
   matter of requested precision. Both solvers are warmed up on 50 solves first; iteration
   counts (ours) and steps (dm_control) are reported.
2. Latency: the arm_ik_controller runs in its own process; this process publishes joint states
   and controller samples, each sample moving the target a distinct amount, and times the arm
   command that reflects each sample (matched by its FK), across processes over DDS.

Last line: one JSON object with ik_median_ms, ik_p99_ms, ik_success_rate, ik_iterations_median,
ik_speedup_vs_dm_control (authors' settings), dm_control_steps_median,
ik_speedup_vs_dm_control_same_tol, dm_control_same_tol_steps_median, teleop_latency_p50_ms,
teleop_latency_p99_ms.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("HATO_GRAPH_BACKEND", "cyclonedds")
os.environ.setdefault("MUJOCO_GL", "egl")

from hato_teleop.ik import ArmIK  # noqa: E402
from hato_teleop.mapping import pose_error  # noqa: E402

from hato import rig, roles  # noqa: E402
from hato.robot.model import arm_mjcf_document, arm_model  # noqa: E402
from hato.stop_signals import popen_held  # noqa: E402

POS_OK, ROT_OK = 1e-3, 0.01
WARMUP = 50
AUTHORS_DM = {"tol": 1e-14, "max_steps": 400}


def same_tol_dm() -> dict:
    ik = ArmIK("left")
    return {"tol": ik.pos_tol + ik.rot_tol, "max_steps": 400}


def make_targets(side: str, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(targets n x 4 x 4, seeds n x 6, true joints n x 6)."""
    rng = np.random.default_rng(seed)
    model = arm_model(side)
    q = rng.uniform(-math.pi, math.pi, (n, 6))
    targets = np.stack([model.fk(qi) for qi in q])
    seeds = q + rng.uniform(-0.05, 0.05, (n, 6))
    return targets, seeds, q


def bench_ours(side: str, targets, seeds) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times (ms), successes and iteration counts of our solver."""
    ik, model = ArmIK(side), arm_model(side)
    for t, s in zip(targets[:WARMUP], seeds[:WARMUP], strict=True):
        ik.solve(t, s)
    times, ok, iters = [], [], []
    for t, s in zip(targets, seeds, strict=True):
        t0 = time.perf_counter()
        r = ik.solve(t, s)
        times.append(time.perf_counter() - t0)
        pe, re = pose_error(model.fk(r.q), t)
        ok.append(bool(r.success and pe < POS_OK and re < ROT_OK))
        iters.append(r.iterations)
    return np.array(times) * 1e3, np.array(ok), np.array(iters)


def bench_dm_control(side: str, targets, seeds, tol: float, max_steps: int
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | str:
    """Times (ms), successes and step counts of dm_control's solver."""
    try:
        from dm_control import mujoco as dm_mujoco
        from dm_control.utils.inverse_kinematics import qpos_from_site_pose
    except Exception as e:  # noqa: BLE001 - report why it is missing, measure the rest
        return f"dm_control unavailable: {e}"
    import mujoco

    physics = dm_mujoco.Physics.from_xml_string(arm_mjcf_document(side))
    site = f"{side}_tool0_site"
    model = arm_model(side)
    times, ok, steps = [], [], []
    for k, (t, s) in enumerate(zip([*targets[:WARMUP], *targets],
                                   [*seeds[:WARMUP], *seeds], strict=True)):
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(t[:3, :3]).reshape(-1))
        physics.data.qpos[:] = s
        t0 = time.perf_counter()
        r = qpos_from_site_pose(physics, site, target_pos=t[:3, 3], target_quat=quat,
                                tol=tol, max_steps=max_steps, inplace=False)
        elapsed = time.perf_counter() - t0
        if k < WARMUP:
            continue
        times.append(elapsed)
        q = np.asarray(r.qpos[:6])
        pe, re = pose_error(model.fk(q), t)
        ok.append(bool(pe < POS_OK and re < ROT_OK))
        steps.append(int(r.steps))
    return np.array(times) * 1e3, np.array(ok), np.array(steps)


# --- latency ----------------------------------------------------------------------------------

def bench_latency(n_samples: int, domain: int) -> tuple[np.ndarray, int] | str:
    """Controller sample -> arm command latency through an arm_ik_controller process."""
    try:
        from hato import graph, topics
        from hato.graph import convert
        from hato.graph.msgs import get_message
    except Exception as e:  # noqa: BLE001
        return f"graph runtime unavailable: {e}"
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    side = "left"
    spec = roles.NodeSpec("arm_ik_controller", "hato_teleop.arm_ik_controller",
                          {"side": side, "translation_scale": 1.0, "input_timeout": 5.0,
                           "max_joint_velocity": 3.0})
    proc = popen_held(spec.program(sys.executable), env=env, cwd=REPO)
    JointState = get_message("sensor_msgs/msg/JointState")
    PoseStamped = get_message("geometry_msgs/msg/PoseStamped")
    ControllerInput = get_message("hato_msgs/msg/ControllerInput")
    model = arm_model(side)
    q0 = rig.arm_reset_rad(side)
    z0 = model.fk(q0)[2, 3]
    got: list[tuple[int, float]] = []
    try:
        graph.init(args=[], domain_id=domain)
        node = graph.Node("teleop_latency_bench")
        q = graph.topic_qos
        pub_js = node.create_publisher(JointState, topics.arm_joint_states(side),
                                       q(topics.arm_joint_states(side)))
        pub_pose = node.create_publisher(PoseStamped, topics.quest_pose(side),
                                         q(topics.quest_pose(side)))
        pub_in = node.create_publisher(ControllerInput, topics.quest_input(side),
                                       q(topics.quest_input(side)))

        def on_cmd(msg):
            qc = np.asarray(msg.position, dtype=float)
            got.append((time.perf_counter_ns(), float(model.fk(qc)[2, 3] - z0)))

        node.create_subscription(JointState, topics.arm_joint_command(side), on_cmd,
                                 q(topics.arm_joint_command(side)))
        ex = graph.executors.SingleThreadedExecutor()
        ex.add_node(node)
        names = rig.arm_joint_names(side)
        inp = ControllerInput()
        inp.trigger = 1.0

        def send_state():
            pub_js.publish(convert.joint_state(names, q0, stamp=node.get_clock().now().to_msg()))

        def pose_at(dz):
            t = np.eye(4)
            t[:3, 3] = [0.0, -1.2 - dz, 0.0]  # Quest y points down: -y is arm z up
            return convert.pose_stamped(t, "quest", node.get_clock().now().to_msg())

        deadline = time.monotonic() + 30.0
        while not got and time.monotonic() < deadline:  # wait for discovery and a command
            send_state()
            pub_in.publish(inp)
            pub_pose.publish(pose_at(0.0))
            ex.spin_once(timeout_sec=0.05)
        if not got:
            return "arm_ik_controller sent no command within 30 s"
        t_end = time.monotonic() + 0.5  # a few more samples at the reference: engaged there
        while time.monotonic() < t_end:
            send_state()
            pub_in.publish(inp)
            pub_pose.publish(pose_at(0.0))
            ex.spin_once(timeout_sec=0.02)
        sent: list[tuple[int, float]] = []
        step = 2e-4  # 0.2 mm per sample: each sample's command is distinguishable
        for i in range(1, n_samples + 1):
            send_state()
            pub_in.publish(inp)
            dz = step * i
            sent.append((time.perf_counter_ns(), dz))
            pub_pose.publish(pose_at(dz))
            t_end = time.perf_counter() + 1.0 / 72.0
            while time.perf_counter() < t_end:
                ex.spin_once(timeout_sec=max(0.0, t_end - time.perf_counter()))
        t_end = time.perf_counter() + 0.5
        while time.perf_counter() < t_end:
            ex.spin_once(timeout_sec=0.05)
        lat = []
        j = 0
        for t_sent, dz in sent:  # first command at or after the send that reflects this dz
            while j < len(got) and got[j][0] < t_sent:
                j += 1
            for k in range(j, len(got)):
                if abs(got[k][1] - dz) < step / 4:
                    lat.append((got[k][0] - t_sent) * 1e-6)
                    break
        ex.shutdown()
        node.destroy_node()
        graph.shutdown()
        return np.array(lat), len(sent)
    finally:
        proc.terminate()
        try:
            proc.wait(5.0)
        except subprocess.TimeoutExpired:
            proc.kill()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=1000, help="IK targets per arm")
    ap.add_argument("--latency-samples", type=int, default=1000)
    ap.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "97")))
    ap.add_argument("--skip-dm-control", action="store_true")
    args = ap.parse_args()
    ours: list[tuple] = []
    dm: dict[str, list[tuple]] = {"authors": [], "same_tol": []}
    dm_settings = {"authors": AUTHORS_DM, "same_tol": same_tol_dm()}
    dm_note = ""
    for k, side in enumerate(rig.SIDES):
        targets, seeds, _ = make_targets(side, args.targets, seed=100 + k)
        r = bench_ours(side, targets, seeds)
        ours.append(r)
        print(f"{side}: hato IK median {np.median(r[0]):.3f} ms, p99 "
              f"{np.percentile(r[0], 99):.3f} ms, success {r[1].mean():.4f}, iterations median "
              f"{np.median(r[2]):g}, mean {r[2].mean():.2f}, max {r[2].max()}", flush=True)
        if args.skip_dm_control:
            continue
        for name, cfg in dm_settings.items():
            d = bench_dm_control(side, targets, seeds, cfg["tol"], cfg["max_steps"])
            if isinstance(d, str):
                dm_note = d
                continue
            dm[name].append(d)
            print(f"{side}: dm_control qpos_from_site_pose ({name}: tol {cfg['tol']:g}, "
                  f"max {cfg['max_steps']} steps) median {np.median(d[0]):.3f} ms, p99 "
                  f"{np.percentile(d[0], 99):.3f} ms, success {d[1].mean():.4f}, steps median "
                  f"{np.median(d[2]):g}, mean {d[2].mean():.2f}, max {d[2].max()}", flush=True)

    def cat(rows: list[tuple], i: int) -> np.ndarray:
        return np.concatenate([row[i] for row in rows])

    t, ok, it = cat(ours, 0), cat(ours, 1), cat(ours, 2)
    out = {"ik_median_ms": float(np.median(t)), "ik_p99_ms": float(np.percentile(t, 99)),
           "ik_success_rate": float(ok.mean()), "ik_iterations_median": float(np.median(it)),
           "ik_iterations_mean": float(it.mean())}
    for name, prefix in (("authors", "dm_control"), ("same_tol", "dm_control_same_tol")):
        rows = dm[name]
        suffix = "" if name == "authors" else "_same_tol"
        if not rows:
            out[f"ik_speedup_vs_dm_control{suffix}"] = None
            continue
        dt, dok, ds = cat(rows, 0), cat(rows, 1), cat(rows, 2)
        out[f"ik_speedup_vs_dm_control{suffix}"] = float(np.median(dt) / np.median(t))
        out[f"{prefix}_median_ms"] = float(np.median(dt))
        out[f"{prefix}_p99_ms"] = float(np.percentile(dt, 99))
        out[f"{prefix}_success_rate"] = float(dok.mean())
        out[f"{prefix}_steps_median"] = float(np.median(ds))
        out[f"{prefix}_steps_mean"] = float(ds.mean())
        out[f"{prefix}_tol"] = dm_settings[name]["tol"]
    if not dm["authors"]:
        print(dm_note or "dm_control skipped", flush=True)
    r = bench_latency(args.latency_samples, args.domain)
    if isinstance(r, str):
        print(f"latency not measured: {r}", flush=True)
        out["teleop_latency_p50_ms"] = out["teleop_latency_p99_ms"] = None
    else:
        lat, n = r
        print(f"latency: {lat.size}/{n} samples matched to a command", flush=True)
        out["teleop_latency_p50_ms"] = float(np.percentile(lat, 50)) if lat.size else None
        out["teleop_latency_p99_ms"] = float(np.percentile(lat, 99)) if lat.size else None
        out["teleop_latency_matched"] = int(lat.size)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
