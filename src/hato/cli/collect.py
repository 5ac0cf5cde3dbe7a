"""``hato collect``: scripted demonstrations at scale, K record graphs in parallel."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hato import collect as core
from hato.robot import ability_hand


def run(args: argparse.Namespace) -> int:
    summary = core.collect(
        args.task, args.episodes, Path(args.out or f"data/collect/{args.task}_{args.init}"),
        jobs=args.jobs, init=args.init, keep=args.keep, first_seed=args.seed, clock=args.clock,
        episode_timeout=args.episode_timeout, settle=args.settle,
        camera_height=args.camera_height, camera_width=args.camera_width, thumb=args.thumb)
    print(json.dumps(summary))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "collect", help="record scripted demonstrations in simulation, several graphs at once",
        description=core.__doc__ + "\nThe last line printed is a JSON summary: task, episodes, "
        "successes, seconds, out (and init, kept, recorded_now, jobs).",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", required=True,
                   help="slippery_handover, block_stacking, wine_pouring or steak_serving")
    p.add_argument("--init", choices=["default", "rare"], default="default",
                   help="sim initialisation (rare: blocks turned every which way)")
    p.add_argument("--thumb", choices=ability_hand.THUMB_MODELS, default=ability_hand.RIG_THUMB,
                   help="the sim hands' thumb model (wine_pouring needs psyonic; default "
                        f"{ability_hand.RIG_THUMB})")
    p.add_argument("--episodes", type=int, required=True,
                   help="number of seeds (episodes) to cover, from --seed on")
    p.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    p.add_argument("--jobs", type=int, default=1,
                   help="record graphs in parallel, each on its own ROS domain (default 1; a "
                        "workstation runs 16)")
    p.add_argument("--out", help="output folder (default data/collect/<task>_<init>); bags go "
                                 "to <out>/bags, the ledger of seeds done to <out>/collect.jsonl")
    p.add_argument("--keep", choices=core.KEEP, default="success",
                   help="which bags to keep: successful ones only (demonstrations; default) or "
                        "all")
    p.add_argument("--clock", choices=["lockstep", "fast", "real_time"], default="lockstep",
                   help="sim clock (default lockstep: the same seed gives the same episode)")
    p.add_argument("--episode-timeout", type=float, default=40.0,
                   help="simulated seconds before an episode counts as failed")
    p.add_argument("--settle", type=float, default=1.0,
                   help="simulated seconds to keep recording after success")
    p.add_argument("--camera-height", type=int, default=240)
    p.add_argument("--camera-width", type=int, default=320)
    p.set_defaults(func=run)
