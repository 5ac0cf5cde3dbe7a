"""``hato up <role>``: start the node set of a role and supervise it (no launch files).

One process per node by default (``--single-process`` runs them all in this one). Ctrl-C or
SIGTERM stops every node: SIGTERM first (rclpy and hato nodes shut down cleanly on it, with exit
status 0, even one that is still starting: nodes start with the stop signals held until their
handlers are in place), SIGKILL after a grace period. A node that
dies is reported and the role exits non-zero, unless ``--restart`` is given.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import os
import signal
import subprocess
import sys
import threading
import time

from hato import roles
from hato.robot import ability_hand
from hato.stop_signals import Terminated, install_stop_handlers, popen_held

GRACE_SEC = roles.STOP_GRACE_S  # nodes without a grace of their own


def _options(args: argparse.Namespace) -> roles.RoleOptions:
    return roles.RoleOptions(
        driver=args.driver, task=args.task, seed=args.seed, init=args.init, thumb=args.thumb,
        source=args.source or ("scripted" if args.driver == "sim" else "oculus"),
        real_time=not args.fast, clock=args.clock, cameras=not args.no_cameras,
        record=args.record, output_dir=args.output_dir, checkpoint=args.checkpoint or "",
        server=args.server, aggregate=args.aggregate, device=args.device, view=args.view,
        view_port=args.view_port, view_grpc_port=args.view_grpc_port,
    )


def _extra_ros_args(args: argparse.Namespace) -> list[str]:
    out: list[str] = []
    for p in args.param or []:
        out += ["-p", p]
    return out


class Supervisor:
    def __init__(self, specs: list[roles.NodeSpec], args: argparse.Namespace) -> None:
        self.specs = specs
        self.args = args
        self.procs: dict[str, subprocess.Popen] = {}
        self.restarts: dict[str, int] = {}
        self.stopping = False
        # --exit-with-parent: the launcher's pid; when this process is handed to another parent
        # (the launcher died, even by SIGKILL), the nodes stop instead of running on unowned
        self.parent = os.getppid() if getattr(args, "exit_with_parent", False) else None

    def _start(self, spec: roles.NodeSpec) -> None:
        cmd = spec.program(sys.executable, self.args.params_file) + _extra_ros_args(self.args)
        popen_held(cmd, keep=lambda p: self.procs.__setitem__(spec.name, p), env=os.environ.copy())

    def start(self) -> None:
        for spec in self.specs:
            self._start(spec)
        width = max(len(s.name) for s in self.specs)
        print(f"hato up {self.args.role}: {len(self.specs)} nodes "
              f"(ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')})", flush=True)
        for spec in self.specs:
            print(f"  {spec.name:<{width}}  pid {self.procs[spec.name].pid:<7}  {spec.module}",
                  flush=True)

    def watch(self) -> int:
        deadline = time.monotonic() + self.args.duration if self.args.duration else None
        while True:
            if deadline is not None and time.monotonic() >= deadline:
                print(f"hato up: --duration {self.args.duration:g}s reached, stopping", flush=True)
                return self.stop(0)
            if self.parent is not None and os.getppid() != self.parent:
                print(f"hato up: the process that started it (pid {self.parent}) is gone, "
                      "stopping", file=sys.stderr, flush=True)
                return self.stop(1)
            for spec in self.specs:
                code = self.procs[spec.name].poll()
                if code is None or self.stopping:
                    continue
                print(f"hato up: node {spec.name} exited with code {code}", file=sys.stderr,
                      flush=True)
                if self.args.restart and self.restarts.get(spec.name, 0) < self.args.max_restarts:
                    self.restarts[spec.name] = self.restarts.get(spec.name, 0) + 1
                    print(f"hato up: restarting {spec.name} "
                          f"({self.restarts[spec.name]}/{self.args.max_restarts})", flush=True)
                    time.sleep(0.5)
                    self._start(spec)
                    continue
                return self.stop(code if code else 1)
            time.sleep(0.2)

    def stop(self, status: int) -> int:
        """SIGTERM every node, then SIGKILL each one still running after its own grace time
        (long for the recorder, which finishes its bag first). Nothing cuts this short: a
        further Ctrl-C or SIGTERM is only reported, and a node slow to be reaped after SIGKILL
        is waited for, so no node is left running."""
        self.stopping = True
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, _already_stopping)
        grace = {s.name: getattr(s, "stop_grace_s", GRACE_SEC) for s in self.specs}
        live = {n: p for n, p in self.procs.items() if p.poll() is None}
        for p in live.values():
            p.send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        told = False
        killed: set[str] = set()
        while live:
            live = {n: p for n, p in live.items() if p.poll() is None}
            for name, p in live.items():
                if name not in killed and time.monotonic() - t0 >= grace.get(name, GRACE_SEC):
                    print(f"hato up: {name} did not stop within {grace.get(name, GRACE_SEC):g} "
                          "s of SIGTERM: killing it", file=sys.stderr, flush=True)
                    p.send_signal(signal.SIGKILL)  # a no-op once it ended
                    killed.add(name)
            if live and not told and time.monotonic() - t0 > GRACE_SEC:
                print(f"hato up: waiting for {', '.join(live)} to finish", flush=True)
                told = True
            time.sleep(0.05)
        print("hato up: all nodes stopped", flush=True)
        return status


def _already_stopping(_signum=None, _frame=None) -> None:
    # os.write, not print: a handler that prints while the main thread prints raises
    os.write(2, b"hato up: stopping the nodes already\n")


def _node_class(module_name: str):
    from hato import graph

    module = importlib.import_module(module_name)
    cls = getattr(module, "NODE_CLASS", None)
    if cls is None:
        found = [c for _n, c in inspect.getmembers(module, inspect.isclass)
                 if issubclass(c, graph.Node) and c is not graph.Node and c.__module__ == module_name]
        if len(found) != 1:
            raise RuntimeError(f"{module_name}: cannot tell which Node class to run in one process")
        cls = found[0]
    return cls


def _interrupt(_signum, _frame) -> None:
    raise Terminated  # not KeyboardInterrupt itself: see hato.stop_signals


def run_single_process(specs: list[roles.NodeSpec], args: argparse.Namespace) -> int:
    from hato import graph

    graph.init(args=[])
    ex = graph.executors.MultiThreadedExecutor(num_threads=max(4, len(specs)))
    nodes = []
    try:
        for spec in specs:
            ros_args = spec.command("python", args.params_file)[3:] + _extra_ros_args(args)
            nodes.append(_node_class(spec.module)(cli_args=ros_args))
            ex.add_node(nodes[-1])
        print(f"hato up {args.role}: {len(nodes)} nodes in one process: "
              + ", ".join(s.name for s in specs), flush=True)
        signal.signal(signal.SIGTERM, _interrupt)
        deadline = time.monotonic() + args.duration if args.duration else None
        while graph.ok() and (deadline is None or time.monotonic() < deadline):
            ex.spin_once(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        ex.shutdown()
        for n in nodes:
            close = getattr(n, "close", None)
            if callable(close):
                close()
            n.destroy_node()
        graph.shutdown()
    return 0


def up(args: argparse.Namespace) -> int:
    specs = roles.build(args.role, _options(args))
    if args.list:
        for s in specs:
            print(" ".join(s.command("python", args.params_file) + _extra_ros_args(args)))
        return 0
    if args.single_process:
        return run_single_process(specs, args)
    sup = Supervisor(specs, args)
    # SIGTERM and Ctrl-C stop the nodes; a further SIGTERM while they stop must not cut that
    # short (the nodes would be left running)
    install_stop_handlers(on_repeated_term=_already_stopping)
    try:
        sup.start()
        return sup.watch()
    except KeyboardInterrupt:
        return sup.stop(0)


def register(sub: argparse._SubParsersAction) -> None:
    lines = "\n".join(f"  {name:<16} {doc}" for name, (_f, doc) in roles.ROLES.items())
    p = sub.add_parser(
        "up", help="start the node set of a role (sim, teleop, record, ...)",
        description=f"Start and supervise the nodes of a role.\n\nroles:\n{lines}",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("role", choices=list(roles.ROLES))
    p.add_argument("--driver", choices=roles.DRIVERS, default="sim",
                   help="rig: MuJoCo simulation (sim) or the hardware drivers (hw)")
    p.add_argument("--task", default="slippery_handover",
                   help="sim task: slippery_handover, block_stacking, wine_pouring, steak_serving")
    p.add_argument("--seed", type=int, default=0, help="sim seed of the first episode")
    p.add_argument("--init", choices=["default", "rare"], default="default",
                   help="sim initialisation")
    p.add_argument("--thumb", choices=ability_hand.THUMB_MODELS, default=ability_hand.RIG_THUMB,
                   help="the sim hands' thumb model: psyonic (the real hand's chain; wine_pouring "
                        f"needs it) or ability (the earlier, shorter one); default "
                        f"{ability_hand.RIG_THUMB}")
    p.add_argument("--source", choices=["oculus", "scripted", "replay"],
                   help="quest_reader source: the Quest app over adb, the scripted operator, a bag "
                        "(default: scripted with --driver sim, oculus with --driver hw)")
    p.add_argument("--record", action="store_true", help="add the recorder (teleop role)")
    p.add_argument("--output-dir", default="data/bags", help="where the recorder writes bags")
    p.add_argument("--checkpoint", help="policy checkpoint directory (deploy, inference-server)")
    p.add_argument("--server", choices=roles.SERVERS, default="local",
                   help="deploy: start the inference server here (local), use one elsewhere on "
                        "the ROS domain (remote), or run the model in the policy node, "
                        "synchronously (none, for debugging)")
    p.add_argument("--aggregate", default="auto",
                   help="deploy: how the policy node combines action chunks: auto (the "
                        "checkpoint's: inpaint for a policy trained with a committed prefix, "
                        "else mean), mean, exp, latest, open_loop or inpaint")
    p.add_argument("--device", default="auto",
                   help="torch device of the model: auto (cuda when present), cpu, cuda")
    p.add_argument("--view", action="store_true",
                   help="add the browser viewer (prints the URL to open; see `hato view`)")
    p.add_argument("--view-port", type=int, default=9090, help="web viewer port with --view")
    p.add_argument("--view-grpc-port", type=int, default=9876,
                   help="port of the viewer's data server with --view")
    p.add_argument("--fast", action="store_true",
                   help="run the simulation as fast as possible (nodes follow /clock)")
    p.add_argument("--clock", choices=["real_time", "fast", "lockstep"], default="",
                   help="the simulation's clock (overrides --fast): lockstep advances one "
                        "control tick once every controller answered the last (deterministic)")
    p.add_argument("--no-cameras", action="store_true", help="do not render sim cameras")
    p.add_argument("--params-file", help="a ROS 2 params file passed to every node")
    p.add_argument("-p", "--param", action="append", metavar="[NODE:]NAME:=VALUE",
                   help="a parameter for every node, or for NODE only (repeatable)")
    p.add_argument("--single-process", action="store_true",
                   help="run every node in this process (one DDS participant)")
    p.add_argument("--restart", action="store_true", help="restart a node that dies")
    p.add_argument("--max-restarts", type=int, default=5)
    p.add_argument("--duration", type=float, help="stop the role after this many seconds")
    p.add_argument("--exit-with-parent", action="store_true",
                   help="stop the role when the process that started it ends (for launchers "
                        "such as hato collect: a killed launcher leaves no graph behind)")
    p.add_argument("--list", action="store_true", help="print the node commands and exit")
    p.set_defaults(func=up)
