"""``hato demo``: the main job in simulation, end to end, with one command.

It records a handful of scripted episodes through the ``record`` role (sim bridge, scripted
operator through the Quest reader, IK arm and hand controllers, recorder) on a ROS domain of its
own, with the episode driver of ``hato collect`` (hato.collect): for each seed reset the sim,
start the recorder, let the scripted operator teleoperate until the task succeeds (or times out),
stop. Then it builds the training dataset from the bags and writes the contact sheet of one
episode. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path


def demo(args: argparse.Namespace) -> int:
    from hato import collect

    out = Path(args.out).resolve()
    bags_dir = out / "bags"
    if not args.keep:  # a fresh demo: bags and the ledger of an earlier run go
        shutil.rmtree(bags_dir, ignore_errors=True)
        (out / collect.LEDGER).unlink(missing_ok=True)
    print(f"hato demo: recording {args.episodes} {args.task} episodes (logs: {out / 'logs'})",
          flush=True)
    summary = collect.collect(
        args.task, args.episodes, out, jobs=1, keep="all", first_seed=args.seed,
        clock="real_time" if args.real_time else "lockstep",
        episode_timeout=args.episode_timeout, settle=args.settle,
        camera_height=args.camera_height, camera_width=args.camera_width)
    results = [r for s, r in sorted(collect.read_ledger(out).items())
               if args.seed <= s < args.seed + args.episodes]

    from hato.data import bags as bag_tools
    from hato.data import view
    from hato.data.build import BuildConfig, build_dataset

    paths = bag_tools.find_bags([bags_dir])
    if not paths:
        raise RuntimeError(f"no episode bags were written to {bags_dir}")
    dataset_dir = out / "dataset"
    report = build_dataset(paths, dataset_dir, BuildConfig(), overwrite=True)
    sheet = view.render(paths[0], out / "episode_sheet.png")
    print(f"\nrecorded {len(results)} {args.task} episodes, {summary['successes']} successful:")
    for r in results:
        print(f"  seed {r['seed']:>3}: {'success' if r['success'] else 'FAILED '}  "
              f"({r.get('sim_seconds', 0.0):.1f} s simulated)")
    print(f"bags:      {bags_dir}")
    print(f"dataset:   {dataset_dir} ({report.episodes} episodes, {report.steps} steps)")
    print(f"sheet:     {sheet}")
    print(json.dumps({"episodes": len(paths), "steps": report.steps, "dataset": str(dataset_dir),
                      "bags": str(bags_dir), "successes": summary["successes"]}))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="record scripted teleop episodes in simulation and build a "
                                    "dataset from them (the main job, end to end)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="slippery_handover", help="sim task (default slippery_handover)")
    p.add_argument("--episodes", type=int, default=5, help="episodes to record (default 5)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    p.add_argument("--out", default="data/demo", help="output folder (default data/demo)")
    p.add_argument("--episode-timeout", type=float, default=40.0,
                   help="simulated seconds before an episode is stopped as failed")
    p.add_argument("--settle", type=float, default=1.0,
                   help="simulated seconds to keep recording after success")
    p.add_argument("--camera-height", type=int, default=240)
    p.add_argument("--camera-width", type=int, default=320)
    p.add_argument("--real-time", action="store_true",
                   help="run the sim in real time (default: lockstep, as fast as the controllers "
                        "answer, nodes on /clock)")
    p.add_argument("--keep", action="store_true", help="keep bags from an earlier run")
    p.set_defaults(func=demo)
