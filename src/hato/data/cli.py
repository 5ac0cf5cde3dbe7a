"""``hato record``, ``hato bag`` and ``hato dataset`` subcommands."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

FAST_SAMPLE_PER_TOPIC = 20  # messages decoded per topic by `hato bag check --fast`
EXPORT_FORMATS = ("lerobot",)


def register(subparsers: argparse._SubParsersAction) -> None:
    rec = subparsers.add_parser("record", help="control the running recorder node")
    rsub = rec.add_subparsers(dest="record_command", metavar="<action>", required=True)
    for action, text in (("start", "start an episode"), ("stop", "stop and save the episode"),
                         ("discard", "throw the current episode away")):
        p = rsub.add_parser(action, help=text)
        p.add_argument("--meta", default="", help="JSON object stored with the episode, e.g. "
                       "'{\"success\": true}' on stop (the operator's mark)")
        if action == "stop":
            p.add_argument("--success", action="store_true", help="mark the episode successful")
            p.add_argument("--failure", action="store_true", help="mark the episode failed")
        p.add_argument("--timeout", type=float, default=5.0,
                       help="seconds to wait for the recorder to answer")
        p.set_defaults(func=_record, action=action)

    bag = subparsers.add_parser("bag", help="inspect, check, replay, view or repair episode bags")
    bsub = bag.add_subparsers(dest="bag_command", metavar="<action>", required=True)
    p = bsub.add_parser("info", help="topics, counts, rates, duration, episode metadata, drops")
    p.add_argument("bag", type=Path)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_bag_info)
    p = bsub.add_parser("check", help="every episode readable, complete and consistent: every "
                        "message is decoded, failures are counted per topic")
    p.add_argument("dir", type=Path, nargs="+", help="episode bags or directories of them")
    p.add_argument("--allow-incomplete", action="store_true",
                   help="do not count incomplete (e.g. repaired) episodes as problems")
    p.add_argument("--fast", action="store_true",
                   help="decode only a sample of each topic (every ceil(n/"
                        f"{FAST_SAMPLE_PER_TOPIC})-th message and the last, about "
                        f"{FAST_SAMPLE_PER_TOPIC} per topic) instead of every message; all are "
                        "still read and counted")
    p.set_defaults(func=_bag_check)
    p = bsub.add_parser("replay", help="publish a bag into the graph (with /clock)")
    p.add_argument("bag", type=Path)
    p.add_argument("--rate", type=float, default=1.0, help="speed factor (2.0 = twice as fast)")
    p.add_argument("--loop", action="store_true")
    p.add_argument("--topics", nargs="*", default=None, help="only these topics")
    p.add_argument("--no-clock", action="store_true", help="do not publish /clock")
    p.set_defaults(func=_bag_replay)
    p = bsub.add_parser("view", help="PNG contact sheet of camera frames and signal plots")
    p.add_argument("bag", type=Path)
    p.add_argument("--out", type=Path, default=None, help="PNG path (default <bag>.view.png beside the bag)")
    p.add_argument("--frames", type=int, default=8, help="frames per camera")
    p.set_defaults(func=_bag_view)
    p = bsub.add_parser("repair", help="rebuild index and metadata of a bag left by a crash")
    p.add_argument("bag", type=Path, nargs="+")
    p.add_argument("--keep-damaged", action="store_true",
                   help="keep the original storage file as <name>.damaged")
    p.set_defaults(func=_bag_repair)

    ds = subparsers.add_parser("dataset", help="build training datasets from episode bags, "
                               "export them (LeRobot)")
    dsub = ds.add_subparsers(dest="dataset_command", metavar="<action>", required=True)
    p = dsub.add_parser("build", help="resample episodes into a memory-mapped dataset")
    p.add_argument("bags", type=Path, nargs="+", help="episode bags or directories of them")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--rate", type=float, default=10.0, help="step rate in Hz (paper: 10)")
    p.add_argument("--cameras", nargs="+", default=None, help="subset of the rig's cameras")
    p.add_argument("--size", type=int, nargs=2, metavar=("H", "W"), default=(240, 320),
                   help="image size")
    p.add_argument("--fields", nargs="+", default=None,
                   help="eef_pose hand_joints touch arm_joints rgb depth (default all)")
    p.add_argument("--engaged", default="trigger_or_command",
                   choices=["trigger", "command", "trigger_or_command", "all"],
                   help="which steps count as teleop engaged")
    p.add_argument("--max-staleness", type=float, default=0.5,
                   help="drop steps whose observation is older than this (s)")
    p.add_argument("--test-fraction", type=float, default=0.1)
    p.add_argument("--seed", type=int, default=0, help="split seed")
    p.add_argument("--subsets", type=int, nargs="*", default=[10, 25, 50, 75, 100],
                   help="nested training subset sizes (episodes)")
    p.add_argument("--include-incomplete", action="store_true",
                   help="use incomplete/repaired episodes too")
    p.add_argument("--require-success", action="store_true",
                   help="skip episodes marked or detected as failed")
    p.add_argument("--overwrite", action="store_true")
    p.set_defaults(func=_dataset_build)
    p = dsub.add_parser(
        "export", help="write a built dataset in another format (LeRobot v3.0)",
        description="Write a dataset made by `hato dataset build` as a LeRobot v3.0 dataset: "
                    "parquet frames (state, touch, arm joints, action, depth as 16-bit PNG), "
                    "one MP4 per camera, meta/ (info, stats, tasks, episodes) and a README "
                    "card. It is written beside --out and renamed into place when complete. "
                    "See docs/data.md for the field mapping.")
    p.add_argument("--format", required=True, choices=EXPORT_FORMATS,
                   help="output format (lerobot: LeRobot v3.0)")
    p.add_argument("--dataset", type=Path, required=True,
                   help="dataset directory written by `hato dataset build`")
    p.add_argument("--out", type=Path, required=True, help="output directory (new or empty)")
    p.add_argument("--fps", type=int, default=None,
                   help="frame rate; must equal the dataset's step rate (default: that rate, "
                        "10 Hz for the paper's datasets)")
    p.add_argument("--video-codec", default="auto", choices=("auto", "av1", "h264"),
                   help="colour video codec (auto: AV1 where PyAV encodes it, else H.264)")
    p.add_argument("--task-text", default=None,
                   help="task description for every episode (default: each episode's task "
                        "name, e.g. slippery_handover)")
    p.add_argument("--force", action="store_true", help="replace a non-empty --out")
    p.set_defaults(func=_dataset_export)


def _record(args: argparse.Namespace) -> int:
    from hato import graph, topics
    from hato.graph.msgs import get_message

    extra = json.loads(args.meta) if args.meta else {}
    if not isinstance(extra, dict):
        raise ValueError("--meta must be a JSON object")
    if getattr(args, "success", False) and getattr(args, "failure", False):
        raise ValueError("--success and --failure exclude each other")
    if getattr(args, "success", False):
        extra["success"] = True
    if getattr(args, "failure", False):
        extra["success"] = False
    text = args.action + (" " + json.dumps(extra) if extra else "")
    graph.init(args=[])
    node = graph.Node("hato_record_cli")
    try:
        status: list = []
        node.create_subscription(get_message("hato_msgs/msg/RecorderStatus"),
                                 topics.RECORDER_STATUS, status.append,
                                 graph.topic_qos(topics.RECORDER_STATUS))
        pub = node.create_publisher(get_message("std_msgs/msg/String"), topics.RECORDER_COMMAND,
                                    graph.topic_qos(topics.RECORDER_COMMAND))
        deadline = time.monotonic() + args.timeout
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            graph.spin_once(node, timeout_sec=0.05)
        if pub.get_subscription_count() == 0:
            raise RuntimeError("no recorder is listening on /recorder/command (is `hato up "
                               "record` running, on this ROS_DOMAIN_ID?)")
        while not status and time.monotonic() < deadline:
            graph.spin_once(node, timeout_sec=0.05)
        before = status[-1] if status else None
        msg = get_message("std_msgs/msg/String")()
        msg.data = text
        pub.publish(msg)
        want = {"start": True, "stop": False, "discard": False}[args.action]
        while time.monotonic() < deadline:
            graph.spin_once(node, timeout_sec=0.05)
            if status and status[-1] is not before and status[-1].recording == want:
                s = status[-1]
                print(f"recorder: {'recording ' + s.episode if s.recording else 'idle'}; "
                      f"saved {s.episodes_saved}, discarded {s.episodes_discarded}"
                      + (f"; last: {s.path}" if s.path else "")
                      + (f"; error: {s.last_error}" if s.last_error else ""))
                return 1 if s.last_error else 0
        print("recorder did not confirm within the timeout", file=sys.stderr)
        return 1
    finally:
        node.destroy_node()
        if graph.ok():
            graph.shutdown()


def _bag_info(args: argparse.Namespace) -> int:
    from hato.data import bags

    info = bags.bag_info(args.bag)
    print(json.dumps(info.to_dict(), indent=1) if args.json else bags.format_info(info))
    return 0


def _bag_check(args: argparse.Namespace) -> int:
    from hato.data import bags

    paths = bags.find_bags(args.dir)
    if not paths:
        print("no episode bags found")
        return 1
    bad = 0
    sample = FAST_SAMPLE_PER_TOPIC if args.fast else None
    for p in paths:
        report = bags.check_bag_report(p, require_complete=not args.allow_incomplete,
                                       sample=sample)
        decoded = sum(report.decoded.values())
        what = (f"{decoded} of {report.messages} messages decoded"
                + (f" (--fast: about {sample} per topic)" if sample else ""))
        if report.problems:
            bad += 1
            print(f"FAIL {p}  ({what})")
            for line in report.problems:
                print(f"     - {line}")
        else:
            print(f"ok   {p}  ({what})")
    print(f"{len(paths) - bad}/{len(paths)} episodes ok")
    return 1 if bad else 0


def _bag_replay(args: argparse.Namespace) -> int:
    from hato.data.replay import replay

    n = replay(args.bag, rate=args.rate, loop=args.loop, topic_filter=args.topics,
               clock_topic=not args.no_clock)
    print(f"replayed {n} messages")
    return 0


def _bag_view(args: argparse.Namespace) -> int:
    from hato.data.view import render

    print(render(args.bag, args.out, frames=args.frames))
    return 0


def _bag_repair(args: argparse.Namespace) -> int:
    from hato.data import bags

    status = 0
    for p in args.bag:
        try:
            s = bags.repair_bag(p, keep_damaged=args.keep_damaged)
        except bags.BagError as e:
            print(f"FAIL {e}")
            status = 1
            continue
        span = ((s["last_ns"] - s["first_ns"]) * 1e-9) if s["messages"] else 0.0
        print(f"repaired {p}: {s['messages']} messages over {span:.2f} s recovered")
    return status


def _dataset_build(args: argparse.Namespace) -> int:
    from hato import rig
    from hato.data.build import BuildConfig, build_dataset

    cfg = BuildConfig(
        rate_hz=args.rate,
        cameras=tuple(args.cameras) if args.cameras else rig.CAMERAS,
        image_size=tuple(args.size),
        fields=tuple(args.fields) if args.fields else BuildConfig().fields,
        engaged=args.engaged,
        max_staleness_s=args.max_staleness,
        test_fraction=args.test_fraction,
        seed=args.seed,
        subsets=tuple(args.subsets),
        include_incomplete=args.include_incomplete,
        require_success=args.require_success,
    )
    report = build_dataset(args.bags, args.out, cfg, overwrite=args.overwrite,
                           report=lambda s: print(s, file=sys.stderr))
    print(f"dataset {report.out}: {report.episodes} episodes, {report.steps} steps, "
          f"{len(report.skipped)} skipped, {len(report.undecodable)} undecodable messages "
          f"skipped, {report.mb_per_s:.1f} MB/s")
    return 0


def _dataset_export(args: argparse.Namespace) -> int:
    from hato.data.lerobot import ExportConfig, export_lerobot

    cfg = ExportConfig(fps=args.fps, video_codec=args.video_codec, task_text=args.task_text,
                       force=args.force)
    r = export_lerobot(args.dataset, args.out, cfg)
    print(f"lerobot dataset {r.out}: {r.episodes} episodes, {r.frames} frames at {r.fps} fps, "
          f"{r.codec} video, {r.bytes_written / 1e6:.1f} MB in {r.seconds:.1f} s")
    return 0
