"""Scripted-operator success over seeds, in process and through the graph.

In process: the scripted operator drives the mapping/IK/hand cores and the Sim class directly
(fast, no transport). Through the graph: every seed starts the teleop role with the sim as the
rig and the scripted Quest source, each node in its own process, the sim on the lockstep clock
by default (hato_teleop.graph_episode). The suite runs seed 0 of each task through the graph;
this script runs all of them. A task is ``name`` or ``name:init`` (block_stacking:rare); a task
without a scripted operator is reported as such, with no count.

Last line: one JSON object with the success counts per task and mode.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time

os.environ.setdefault("HATO_GRAPH_BACKEND", "cyclonedds")
os.environ.setdefault("MUJOCO_GL", "egl")

TASKS = ("slippery_handover", "block_stacking", "block_stacking:rare", "wine_pouring",
         "steak_serving")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--tasks", nargs="+", default=list(TASKS))
    ap.add_argument("--mode", choices=("both", "inprocess", "graph"), default="both")
    ap.add_argument("--clock", choices=("lockstep", "fast", "real_time"), default="lockstep",
                    help="the sim clock of the graph runs")
    ap.add_argument("--thumb", default=None,
                    help="the sim hands' thumb model (hato.robot.ability_hand.THUMB_MODELS; "
                         "default the rig's)")
    ap.add_argument("--domain", type=int, default=None,
                    help="ROS domain of the graph runs (default: one claimed like a collection's)")
    args = ap.parse_args()
    # SIGTERM unwinds like Ctrl-C, so a running episode stops its node processes on the way out.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    from hato_teleop.plans import PLANS, THUMBS

    from hato.robot import ability_hand

    thumb = args.thumb or ability_hand.RIG_THUMB
    out: dict[str, object] = {"seeds": args.seeds, "clock": args.clock, "thumb": thumb}
    tasks = []
    for spec in args.tasks:
        task, _, init = spec.partition(":")
        if task not in PLANS:
            out[f"{spec}_operator"] = "none"
            print(f"{spec}: no scripted operator", flush=True)
        elif thumb not in THUMBS[task]:
            out[f"{spec}_operator"] = f"needs thumb {THUMBS[task][0]}"
            print(f"{spec}: its operator needs the {THUMBS[task][0]} thumb", flush=True)
        else:
            tasks.append((spec, task, init or "default"))
    if args.mode in ("both", "inprocess"):
        from hato_sim.sim import Sim
        from hato_teleop.inprocess import run_episode

        for spec, task, init in tasks:
            sim = Sim(task, 0, init, camera_height=48, camera_width=64, thumb=thumb)
            ok, t0 = 0, time.monotonic()
            for seed in range(args.seeds):
                r = run_episode(task, seed, init=init, sim=sim)
                ok += r.success
                print(f"inprocess {spec} seed {seed}: success={r.success} pickup={r.pickup} "
                      f"t={r.sim_time:.1f}s ik_failures={r.ik_failures}", flush=True)
            sim.close()
            out[f"{spec}_inprocess_success"] = ok
            out[f"{spec}_inprocess_wall_s"] = round(time.monotonic() - t0, 1)
    if args.mode in ("both", "graph"):
        if args.domain is None:
            from hato.collect import claim_domain

            args.domain, _lock = claim_domain()  # held until the process exits
        os.environ.update(ROS_DOMAIN_ID=str(args.domain),
                          ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        from hato_teleop.graph_episode import EpisodeTimeout, run

        for spec, task, init in tasks:
            ok, incomplete, t0 = 0, 0, time.monotonic()
            for seed in range(args.seeds):
                try:
                    r = run(task, seed, clock=args.clock, init=init, thumb=thumb)
                    success, pickup, st = r.success, r.pickup, r.sim_time
                except EpisodeTimeout as e:  # no outcome: counted apart, not as a failure
                    incomplete += 1
                    print(f"graph {spec} seed {seed}: {e}", flush=True)
                    continue
                except RuntimeError as e:
                    success, pickup, st = False, False, 0.0
                    print(f"graph {spec} seed {seed}: {e}", flush=True)
                ok += success
                print(f"graph {spec} seed {seed}: success={success} pickup={pickup} "
                      f"t={st:.1f}s", flush=True)
            out[f"{spec}_graph_success"] = ok
            out[f"{spec}_graph_incomplete"] = incomplete
            out[f"{spec}_graph_wall_s"] = round(time.monotonic() - t0, 1)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
