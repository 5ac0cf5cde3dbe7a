"""The ``hato`` command: start node sets, inspect the graph, record, build datasets, simulate."""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import signal
import sys

# Areas that add their own subcommands: module path -> what it adds (for the error message).
_AREAS = (
    "hato.cli.up",
    "hato.cli.graph_cmds",
    "hato.data.cli",
    "hato_sim.cli",
    "hato_policy.cli",
    "hato.cli.demo",
    "hato.cli.collect",
    "hato.docs",
    "hato.viewer.cli",
)

DESCRIPTION = """\
hato: bimanual visuotactile teleoperation (two UR5e arms, two Ability Hands, Quest 2
controllers), recording, datasets and policies, as a ROS 2 node graph.

Start a node set with `hato up <role>` (sim, teleop, record, ...), look at the graph with
`hato node list` / `hato topic list|echo|hz|pub`, and see `hato <command> --help` for each
command. Runs on rclpy when ROS 2 is sourced, else on Cyclone DDS (HATO_GRAPH_BACKEND)."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hato", description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--domain-id", type=int,
                        help="ROS domain id for this command (default: $ROS_DOMAIN_ID or 0)")
    sub = parser.add_subparsers(dest="command", metavar="<command>", required=True)
    for module in _AREAS:
        if importlib.util.find_spec(module.rsplit(".", 1)[0]) is None:
            continue
        try:
            if importlib.util.find_spec(module) is None:
                continue
        except ModuleNotFoundError:
            continue
        importlib.import_module(module).register(sub)
    return parser


def _exit_on_sigterm(signum: int, _frame: object) -> None:
    """SIGTERM unwinds like an exception, so commands that start node processes (collect,
    eval, demo) stop them in their ``finally`` blocks instead of leaving them running."""
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _exit_on_sigterm)  # `hato up` installs its own
    if args.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except (ValueError, KeyError, FileNotFoundError, RuntimeError) as exc:
        print(f"hato {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
