"""``hato view``: the live rig, or a recorded episode, in a browser."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view", help="live view of the running rig in a browser (or of a recorded bag)",
        description="Start the viewer node and rerun's web viewer on localhost and print the URL "
                    "to open. Shows the three cameras (colour, depth), touch heatmaps and sums, "
                    "arm and hand joints measured vs commanded, Quest trigger/grip, EEF poses and "
                    "sim objects in 3-D, the latest policy chunk, task and recorder state. With "
                    "--bag, shows a recorded episode with a time slider instead (or writes an "
                    ".rrd file with --save; open it with `rerun --web-viewer FILE`).")
    p.add_argument("--port", type=int, default=9090, help="HTTP port of the web viewer page")
    p.add_argument("--grpc-port", type=int, default=9876,
                   help="port of rerun's data server the page connects to")
    p.add_argument("--rate", type=float, default=5.0,
                   help="camera frames drawn per second and stream (default 5)")
    p.add_argument("--state-rate", type=float, default=20.0,
                   help="joint/touch/pose updates per second and topic (live view)")
    p.add_argument("--image-scale", type=float, default=0.5,
                   help="camera frames are shrunk by this factor (default 0.5)")
    p.add_argument("--bag", type=Path, help="show this recorded episode instead of the live rig")
    p.add_argument("--save", type=Path, metavar="FILE.rrd",
                   help="write the view to an .rrd file instead of serving the page")
    p.add_argument("--duration", type=float, help="stop after this many seconds")
    p.set_defaults(func=view)


def view(args: argparse.Namespace) -> int:
    if args.save is not None and args.save.suffix != ".rrd":
        raise ValueError(f"--save: {args.save} should end in .rrd")
    if args.bag is not None:
        return _view_bag(args)
    from hato.viewer import viewer_node

    params = {"web_port": args.port, "grpc_port": args.grpc_port, "image_rate_hz": args.rate,
              "state_rate_hz": args.state_rate, "image_scale": args.image_scale}
    if args.save is not None:
        params["save_path"] = str(args.save)
    argv = ["hato view", "--ros-args"]
    for k, v in params.items():
        argv += ["-p", f"{k}:={v}"]
    if args.duration:
        import _thread
        import threading

        timer = threading.Timer(args.duration, _thread.interrupt_main)
        timer.daemon = True
        timer.start()
    return viewer_node.main(argv)


def _view_bag(args: argparse.Namespace) -> int:
    from hato.data import bags
    from hato.viewer import bag, rerun_log
    from hato.viewer.rerun_log import RigLogger
    from hato.viewer.viewer_node import serve

    if not bags.is_bag_dir(args.bag):
        raise FileNotFoundError(f"--bag {args.bag}: not a rosbag2 episode directory")
    rec = bag.bag_recording(args.bag)
    url = ""
    if args.save is not None:
        rec.save(str(args.save), default_blueprint=rerun_log.blueprint(time_panel=True))
    else:
        url = serve(rec, args.port, args.grpc_port, memory_limit="4GiB", time_panel=True)
        print(f"hato view: open {url}  (Ctrl-C to stop)", flush=True)
    result = bag.log_bag(args.bag, RigLogger(rec, image_scale=args.image_scale),
                         image_rate_hz=args.rate, progress=sys.stderr.isatty())
    n = sum(result.logged.values())
    span = (result.end_ns - result.start_ns) * 1e-9
    print(f"hato view: {args.bag}: {n} messages on {len(result.logged)} topics over {span:.1f} s"
          + (f", {len(result.bad)} topics with undecodable messages" if result.bad else ""),
          flush=True)
    rec.flush()
    if args.save is not None:
        rec.disconnect()
        print(f"hato view: wrote {args.save} (open it with `rerun --web-viewer {args.save}`)")
        return 0
    deadline = time.monotonic() + args.duration if args.duration else None
    while deadline is None or time.monotonic() < deadline:
        time.sleep(0.2)
    return 0
