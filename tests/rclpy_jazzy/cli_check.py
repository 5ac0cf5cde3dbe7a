"""The hato commands that join the graph, run on the rclpy stand-in: prints one JSON object
{command: {"rc", "stderr", "error"}} ("error" holds a traceback when one escaped)."""

from __future__ import annotations

import contextlib
import io
import json
import sys
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import harness  # noqa: E402

harness.activate()

import rclpy  # noqa: E402

from hato.cli import main as cli  # noqa: E402

COMMANDS = {
    "record start": ["record", "start", "--timeout", "0.3"],
    "topic pub": ["topic", "pub", "/sim/reset", "hato_msgs/msg/SimReset", "{seed: 7}", "--once"],
    "topic echo": ["topic", "echo", "/left_arm/joint_states", "--once", "--timeout", "0.3"],
    "topic hz": ["topic", "hz", "/left_arm/joint_states", "--window", "2", "--duration", "0.3"],
}  # `hato topic|node list` read rclpy's graph API: tested on real rclpy in tests/ros/


def main() -> int:
    results = {}
    for name, argv in COMMANDS.items():
        err, rc, error = io.StringIO(), None, None
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                rc = cli.main(argv)
            except SystemExit as exc:
                rc = exc.code
            except Exception as exc:  # noqa: BLE001 - reported
                error = "".join(traceback.format_exception(exc))
        if rclpy.ok():
            rclpy.shutdown()
        results[name] = {"rc": rc, "stderr": err.getvalue()[-2000:], "error": error}
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
