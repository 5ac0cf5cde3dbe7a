"""Deployment benchmark: control-loop jitter beside a busy server, server rates, smoothness.

1. Server rate: a PolicyRunner of each preset (cpu-small, paper) predicts back to back on an
   observation decoded from a PolicyObservation message (what the server does per chunk), on this
   CPU: chunks per second (capacity, not offered load), median of the per-call times.
2. Jitter: the deploy graph in separate processes -- sim bridge (real time, the checkpoint's
   cameras at its image size), inference server with the cpu-small checkpoint (predicting
   continuously, so it keeps a core busy), policy node at 10 Hz and then at 30 Hz -- and the
   policy node's own measure of its wall-clock period (p99 of |period - nominal| over the run,
   from /policy/status). Baselines in the same run: the graph without the server, and the
   server at nice 0 instead of its default nice 5.
3. Smoothness: the recorded observations of a dataset episode, replayed through the async loop
   offline (the server takes the newest observation when free, its chunk arrives L control steps
   later, L the measured cpu-small latency at 10 Hz), once per aggregation mode with the same
   model seed: mean absolute second difference of the executed arm joint targets (rad).

Without --checkpoint-small / --checkpoint-paper the script trains checkpoints of each preset for
a few steps on a synthetic dataset: the timings then hold, the smoothness numbers describe an
untrained model. Last line: one JSON object with control_jitter_p99_ms_10hz,
control_jitter_p99_ms_30hz, server_hz_small, server_hz_paper, smoothness_mean, smoothness_exp,
smoothness_open_loop, smoothness_inpaint (and a few more for context).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("HATO_GRAPH_BACKEND", "cyclonedds")
os.environ.setdefault("MUJOCO_GL", "egl")

from hato_policy.ensemble import MODES, TemporalEnsemble  # noqa: E402
from hato_policy.serving import inference_threads  # noqa: E402

from hato import rig, roles, topics  # noqa: E402
from hato.stop_signals import popen_held  # noqa: E402
from hato_policy import observation as ob  # noqa: E402

SL = rig.action_slices()


def log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


# --- checkpoints --------------------------------------------------------------------------------
def synthetic_dataset(root: Path) -> Path:
    from hato.data import synthetic
    from hato.data.build import BuildConfig, build_dataset
    from hato.data.typestore import get_typestore

    ts = get_typestore()
    bags = []
    for i in range(3):
        p = root / "bags" / f"ep{i}"
        synthetic.write_episode(p, ts, synthetic.SynthSpec(duration_s=4.0, seed=i, offset=0.01 * i,
                                                           image_shape=(240, 320)))
        bags.append(p)
    out = root / "dataset"
    build_dataset(bags, out, BuildConfig(test_fraction=0.0, subsets=()), progress=False)
    return out


def make_checkpoint(preset: str, dataset: Path, out: Path, overrides: list[str]) -> Path:
    from hato_policy.config import load_config
    from hato_policy.train import train

    cfg = load_config(preset, overrides=overrides)
    return train(cfg, dataset, out, max_steps=2, progress=False)


# --- 1. server rate -----------------------------------------------------------------------------
def observation_msg(runner, dataset: Path | None, row: int = 0):
    spec = ob.ObservationSpec.of(runner)
    obs = {}
    if dataset is not None:
        from hato.data.dataset import load as open_dataset

        data = open_dataset(dataset)
        for f in spec.fields:
            obs[f] = np.asarray(data.arrays[f][row])
    else:
        h, w = spec.image_size
        for f in spec.fields:
            obs[f] = (np.zeros((h, w, 3), np.uint8) if f.startswith("rgb_") else
                      np.zeros((h, w), np.uint16) if f.startswith("depth_") else
                      np.zeros(2 * ob.PIECES[f], np.float32))
    return ob.encode(row, obs, spec), spec


def server_rate(ckpt: Path, dataset: Path | None, seconds: float, min_calls: int = 5) -> dict:
    from hato_policy.serving import load_runner

    runner = load_runner(str(ckpt), "cpu")  # what the server loads, with its thread count
    msg, spec = observation_msg(runner, dataset)
    times = []
    t_end = time.monotonic() + seconds
    t0 = time.monotonic()
    while time.monotonic() < t_end or len(times) < min_calls:
        t = time.monotonic()
        _step, obs, prefix = ob.decode(msg, spec)
        runner.predict(obs, prefix=prefix)
        times.append(time.monotonic() - t)
    wall = time.monotonic() - t0
    return {"hz": len(times) / wall, "median_s": float(np.median(times)), "calls": len(times)}


# --- 2. jitter ----------------------------------------------------------------------------------
def jitter(ckpt: Path | None, rate_hz: float, seconds: float, fields: list[str],
           image_size: tuple[int, int], server_nice: int = 5) -> dict:
    """Run sim bridge (+ server) + policy node for ``seconds``; the policy node's period stats."""
    from hato import graph
    from hato.graph.msgs import get_message

    cams = [c for c in rig.CAMERAS if f"rgb_{c}" in fields or f"depth_{c}" in fields]
    opts = roles.RoleOptions(driver="sim", task="slippery_handover", seed=10_000,
                             checkpoint=str(ckpt or "unused"),
                             server="local" if ckpt else "remote")
    procs = []
    try:
        for spec in roles.build("deploy", opts):
            extra: dict = {}
            if spec.name == "sim_bridge":
                extra = ({"camera_names": cams, "camera_height": image_size[0],
                          "camera_width": image_size[1]} if cams else {"cameras": False})
            if spec.name == "inference_server":
                extra = {"nice": server_nice}
            if spec.name == "policy_node":
                extra = {"rate_hz": float(rate_hz)}
            popen_held(spec.program(sys.executable, extra=extra), keep=procs.append,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        node = graph.Node(f"bench_deploy_{os.getpid()}")
        got: dict = {}
        node.create_subscription(get_message("diagnostic_msgs/msg/DiagnosticStatus"),
                                 topics.POLICY_STATUS,
                                 lambda m: got.update({kv.key: kv.value for kv in m.values}),
                                 graph.topic_qos(topics.POLICY_STATUS))
        ex = graph.executors.SingleThreadedExecutor()
        ex.add_node(node)
        # wait until the loop runs (and the server serves, when there is one)
        start_deadline = time.monotonic() + 120.0
        while time.monotonic() < start_deadline:
            ex.spin_once(timeout_sec=0.1)
            if got and (ckpt is None or int(got.get("chunks", "0")) > 3):
                break
        t_measure = time.monotonic()
        chunks0 = int(got.get("chunks", "0")) if got else 0
        while time.monotonic() - t_measure < seconds:
            ex.spin_once(timeout_sec=0.1)
        ex.shutdown()
        node.destroy_node()
        return {"p99_ms": float(got.get("period_jitter_p99_ms", "nan")),
                "period_ms": float(got.get("period_mean_ms", "nan")),
                "chunks": int(got.get("chunks", "0")) - chunks0, "state": got.get("state", "")}
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


# --- 3. smoothness ------------------------------------------------------------------------------
def replay(runner, frames: list[dict], mode: str, latency_steps: int, seed: int = 0) -> np.ndarray:
    """Executed actions of the async loop on recorded observations (offline, no actuator)."""
    ens = TemporalEnsemble(mode, runner.horizon, rig.ACTION_DIM)
    spec = ob.ObservationSpec.of(runner)  # recorded frames at the checkpoint's image size
    frames = [ob.fit_observation(f, spec) for f in frames]
    pending: list[tuple[int, int, np.ndarray]] = []  # (arrival step, start step, chunk)
    busy_until = -1
    executed = []
    for t, obs in enumerate(frames):
        for item in [p for p in pending if p[0] == t]:
            ens.add(item[1], item[2])
            pending.remove(item)
        r = ens.action(t)
        if r.action is not None:
            executed.append(r.action)
        if t >= busy_until:  # the server is free: it takes this (the newest) observation
            prefix = None
            if mode == "inpaint":
                prefix = ens.committed(t, min(latency_steps + 1, runner.horizon - 1))
                prefix = prefix if len(prefix) else None
            chunk = np.asarray(runner.predict(obs, prefix=prefix, seed=seed + t), np.float64)
            pending.append((t + latency_steps, t, chunk))
            busy_until = t + latency_steps
    return np.asarray(executed)


def smoothness(actions: np.ndarray) -> float:
    arms = np.concatenate([actions[:, SL["left_arm"]], actions[:, SL["right_arm"]]], axis=1)
    return float(np.abs(np.diff(arms, n=2, axis=0)).mean())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint-small", type=Path, help="a cpu-small checkpoint")
    ap.add_argument("--checkpoint-paper", type=Path, help="a paper-preset checkpoint")
    ap.add_argument("--dataset", type=Path, help="dataset whose observations are replayed")
    ap.add_argument("--episode", type=int, default=0, help="episode of --dataset to replay")
    ap.add_argument("--rate-seconds", type=float, default=20.0, help="per preset")
    ap.add_argument("--jitter-seconds", type=float, default=30.0, help="per control rate")
    ap.add_argument("--steps", type=int, default=120, help="control steps replayed per mode")
    ap.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "97")))
    args = ap.parse_args()
    os.environ.update(ROS_DOMAIN_ID=str(args.domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    from hato import graph

    work = Path(tempfile.mkdtemp(prefix="hato-bench-deploy-"))
    trained = {"small": args.checkpoint_small is not None,
               "paper": args.checkpoint_paper is not None}
    dataset = args.dataset
    if not (args.checkpoint_small and args.checkpoint_paper):
        log("building a synthetic dataset for stand-in checkpoints")
        synth = synthetic_dataset(work)
        dataset = dataset or synth
    small = args.checkpoint_small or make_checkpoint("cpu-small", dataset, work / "small",
                                                     ["train.num_workers=0"])
    paper = args.checkpoint_paper or make_checkpoint(
        "paper", dataset, work / "paper", ["train.batch_size=2", "train.num_workers=0"])
    log(f"checkpoints: small {small}, paper {paper}")

    rate_small = server_rate(small, dataset, args.rate_seconds)
    log(f"server cpu-small: {rate_small}")
    rate_paper = server_rate(paper, dataset, args.rate_seconds, min_calls=3)
    log(f"server paper: {rate_paper}")

    from hato_policy.serving import load_runner

    runner = load_runner(str(small), "cpu")
    graph.init(args=[])
    fields, size = list(runner.obs_fields), tuple(runner.image_size)
    try:
        base = jitter(None, 10.0, args.jitter_seconds / 2, fields, size)
        log(f"jitter 10 Hz, no server: {base}")
        j10_nice0 = jitter(small, 10.0, args.jitter_seconds, fields, size, server_nice=0)
        log(f"jitter 10 Hz, server busy at nice 0: {j10_nice0}")
        j10 = jitter(small, 10.0, args.jitter_seconds, fields, size)
        log(f"jitter 10 Hz, server busy (nice 5, the default): {j10}")
        j30 = jitter(small, 30.0, args.jitter_seconds, fields, size)
        log(f"jitter 30 Hz, server busy (nice 5): {j30}")
    finally:
        graph.shutdown()

    from hato.data.dataset import load as open_dataset

    data = open_dataset(dataset)
    sl = data.episode_slice(args.episode)
    rows = range(sl.start, min(sl.stop, sl.start + args.steps))
    frames = [{f: np.asarray(data.arrays[f][r]) for f in runner.obs_fields} for r in rows]
    latency = max(1, math.ceil(rate_small["median_s"] * 10.0))
    smooth = {}
    for mode in MODES:
        if mode == "latest":
            continue
        acts = replay(runner, frames, mode, latency)
        smooth[mode] = smoothness(acts)
        log(f"smoothness {mode}: {smooth[mode]:.5f} rad over {len(acts)} steps")
    smooth["latest"] = smoothness(replay(runner, frames, "latest", latency))

    result = {
        "control_jitter_p99_ms_10hz": round(j10["p99_ms"], 3),
        "control_jitter_p99_ms_30hz": round(j30["p99_ms"], 3),
        "server_hz_small": round(rate_small["hz"], 3),
        "server_hz_paper": round(rate_paper["hz"], 3),
        "smoothness_mean": round(smooth["mean"], 6),
        "smoothness_exp": round(smooth["exp"], 6),
        "smoothness_open_loop": round(smooth["open_loop"], 6),
        "smoothness_inpaint": round(smooth["inpaint"], 6),
        "smoothness_latest": round(smooth["latest"], 6),
        "control_jitter_p99_ms_10hz_no_server": round(base["p99_ms"], 3),
        "control_jitter_p99_ms_10hz_server_nice0": round(j10_nice0["p99_ms"], 3),
        "server_chunks_in_jitter_runs": [j10_nice0["chunks"], j10["chunks"], j30["chunks"]],
        "latency_steps": latency,
        "checkpoints_given": trained["small"] and trained["paper"], "replayed_steps": len(frames),
        "threads": inference_threads(),
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
