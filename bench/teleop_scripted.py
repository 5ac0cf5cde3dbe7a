"""Scripted-operator success over seeds, in process and through the graph.

In process: the scripted operator drives the mapping/IK/hand cores and the Sim class directly
(fast, no transport). Through the graph: every seed starts the teleop role with the sim as the
rig and the scripted Quest source, each node in its own process, the sim running as fast as it
can with the nodes on /clock (hato_teleop.graph_episode). The suite runs seed 0 of each task
through the graph; this script runs all of them.

Last line: one JSON object with the success counts per task and mode.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("HATO_GRAPH_BACKEND", "cyclonedds")
os.environ.setdefault("MUJOCO_GL", "egl")

TASKS = ("slippery_handover", "block_stacking")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--tasks", nargs="+", default=list(TASKS))
    ap.add_argument("--mode", choices=("both", "inprocess", "graph"), default="both")
    ap.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "96")))
    args = ap.parse_args()
    out: dict[str, object] = {"seeds": args.seeds}
    if args.mode in ("both", "inprocess"):
        from hato_sim.sim import Sim
        from hato_teleop.inprocess import run_episode

        for task in args.tasks:
            sim = Sim(task, 0, camera_height=48, camera_width=64)
            ok, t0 = 0, time.monotonic()
            for seed in range(args.seeds):
                r = run_episode(task, seed, sim=sim, max_time=22.0)
                ok += r.success
                print(f"inprocess {task} seed {seed}: success={r.success} pickup={r.pickup} "
                      f"t={r.sim_time:.1f}s ik_failures={r.ik_failures}", flush=True)
            sim.close()
            out[f"{task}_inprocess_success"] = ok
            out[f"{task}_inprocess_wall_s"] = round(time.monotonic() - t0, 1)
    if args.mode in ("both", "graph"):
        os.environ.update(ROS_DOMAIN_ID=str(args.domain),
                          ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        from hato_teleop.graph_episode import run

        for task in args.tasks:
            ok, t0 = 0, time.monotonic()
            for seed in range(args.seeds):
                try:
                    r = run(task, seed)
                    success, pickup, st = r.success, r.pickup, r.sim_time
                except RuntimeError as e:
                    success, pickup, st = False, False, 0.0
                    print(f"graph {task} seed {seed}: {e}", flush=True)
                ok += success
                print(f"graph {task} seed {seed}: success={success} pickup={pickup} "
                      f"t={st:.1f}s", flush=True)
            out[f"{task}_graph_success"] = ok
            out[f"{task}_graph_wall_s"] = round(time.monotonic() - t0, 1)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
