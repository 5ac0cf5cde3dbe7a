"""Run hato node code on the rclpy stand-in and write what happened as JSON.

    python tests/rclpy_jazzy/harness.py --report out.json MODULE [--ros-args ...]
    python tests/rclpy_jazzy/harness.py --report out.json --factory FILE:FUNC MODULE [...]
    python tests/rclpy_jazzy/harness.py --report out.json --role teleop --option 'driver="sim"'
    python tests/rclpy_jazzy/harness.py --report out.json --role teleop --graph 3

MODULE's ``main(args)`` runs exactly as ``ros2 run`` would run it (``HATO_GRAPH_BACKEND=rclpy``):
rclpy.init, construction, spinning (timers fire on their periods for HATO_STANDIN_SPIN_S seconds), shutdown.
With ``--factory``, FUNC() returns the node factory handed to ``hato.graph.run_node`` in place of
MODULE's own (to give hardware drivers their test doubles). The report lists every node with its
declared parameters, publishers, subscriptions and timers, the log counts, the exit status and
any error.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import importlib.util
import io
import json
import os
import sys
import traceback
from pathlib import Path

STANDIN = Path(__file__).resolve().parent / "standin"


def activate() -> None:
    """Make ``import rclpy`` and the message packages resolve to the stand-in."""
    if str(STANDIN) in sys.path:
        return
    os.environ["HATO_GRAPH_BACKEND"] = "rclpy"
    if "hato.graph" in sys.modules:
        raise RuntimeError("hato.graph was imported before the stand-in was activated")
    sys.path.insert(0, str(STANDIN))
    import rosidl_messages

    rosidl_messages.install()


def _factory(spec: str):
    path, _, func = spec.rpartition(":")
    module_spec = importlib.util.spec_from_file_location("standin_factory", path)
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    return getattr(module, func)()


def run(module: str, args: list[str], factory: str | None = None) -> dict:
    """Run one node program; the report of what it did."""
    activate()
    from rclpy import _standin
    from rclpy.logging import COUNTS

    first = len(_standin.NODES)
    before = dict(COUNTS)
    err = io.StringIO()
    status, error = 0, None
    with contextlib.redirect_stderr(err):
        try:
            argv = [module, *args]
            if factory:
                from hato import graph

                graph.run_node(_factory(factory), argv)
            else:
                importlib.import_module(module).main(argv)
        except SystemExit as exc:
            status = exc.code if isinstance(exc.code, int) else 1
        except BaseException as exc:  # noqa: BLE001 - everything goes into the report
            status, error = 1, "".join(traceback.format_exception(exc))
    import rclpy

    return {"module": module, "args": args, "status": status, "error": error,
            "stderr": err.getvalue()[-20000:],
            "log_counts": {k: v - before.get(k, 0) for k, v in COUNTS.items()},
            "backend_is_standin": Path(rclpy.__file__).resolve().is_relative_to(STANDIN),
            "nodes": [n.report() for n in _standin.NODES[first:]]}


def run_role(role: str, options: dict) -> list[dict]:
    """Run every node of a role one after another in this process, each as its own program
    (init, construct, spin, shutdown), with the exact arguments ``hato up`` gives it."""
    activate()
    from hato import roles

    reports = []
    for spec in roles.build(role, roles.RoleOptions(**options)):
        cmd = spec.command(sys.executable)
        reports.append(run(spec.module, cmd[3:]))
    return reports


# Extra runs for the inventory: programs whose parameters depend on one of their own parameters.
VARIANTS = {"hato_teleop.quest_reader": [{"source": "oculus"}, {"source": "scripted"},
                                         {"source": "replay"}]}


def inventory() -> dict:
    """Every node of every role (both drivers) built once on the stand-in, briefly spun: for each
    role its nodes with their topics, and for each program the parameters it declares. Hardware
    drivers run on their test doubles. A program that stops during construction (a missing
    device, no checkpoint) still reports what it declared before it stopped."""
    activate()
    from rclpy import _standin

    from hato import roles

    _standin.SPIN_S, _standin.MIN_TIMER_CALLS = 0.0, 1
    factories_file = Path(__file__).resolve().parent / "hw_factories.py"
    sys.path.insert(0, str(factories_file.parent))
    import hw_factories

    built: dict[tuple, dict] = {}

    def node_run(spec, extra: dict | None = None) -> dict:
        params = {**spec.params, **(extra or {})}
        key = (spec.module, spec.name, json.dumps(params, sort_keys=True, default=str))
        if key not in built:
            variant = roles.NodeSpec(spec.name, spec.module, params)
            args = variant.command(sys.executable)[3:]
            func = hw_factories.FACTORIES.get(spec.module)
            built[key] = run(spec.module, args, f"{factories_file}:{func}" if func else None)
        return built[key]

    role_graphs: dict[str, list] = {}
    for role in roles.ROLES:
        for driver in roles.DRIVERS:
            # A checkpoint path for roles that run a policy: its nodes stop when they fail to
            # load it, having declared what they declare before.
            options = roles.RoleOptions(driver=driver,
                                        source="scripted" if driver == "sim" else "oculus",
                                        checkpoint="runs/example")
            try:
                specs = roles.build(role, options)
            except ValueError:
                continue
            nodes = []
            for spec in specs:
                report = node_run(spec)
                node = report["nodes"][0] if report["nodes"] else {"parameters": [],
                                                                   "publishers": [],
                                                                   "subscriptions": []}
                nodes.append({"name": spec.name, "module": spec.module,
                              "publishers": sorted({p["topic"] for p in node["publishers"]}),
                              "subscriptions": sorted({s["topic"] for s in node["subscriptions"]})})
            role_graphs[f"{role}:{driver}"] = nodes
    programs: dict[str, list] = {}
    for (module, _name, params), report in list(built.items()):
        programs.setdefault(module, []).append({"params": json.loads(params), "report": report})
    for module, variants in VARIANTS.items():
        spec = next((roles.NodeSpec(f"{module.rsplit('.', 1)[1]}", module, {})
                     for _ in [0]), None)
        for extra in variants:
            report = node_run(spec, extra)
            programs.setdefault(module, []).append({"params": extra, "report": report})
    parameters = {}
    for module, runs in programs.items():
        rows: dict[str, dict] = {}
        for r in runs:
            for node in r["report"]["nodes"][:1]:
                for p in node["parameters"]:
                    row = rows.setdefault(p["name"], {**p, "when": []})
                    row["when"].append(r["params"])
        parameters[module] = {"rows": list(rows.values()), "runs": [r["params"] for r in runs]}
    return {"roles": role_graphs, "parameters": parameters,
            "descriptions": {name: doc for name, (_f, doc) in roles.ROLES.items()}}


def run_graph(role: str, options: dict, seconds: float) -> dict:
    """All nodes of a role in this process on one executor, as ``hato up --single-process``
    builds them, for ``seconds``: messages published by one node reach the others' callbacks
    through CDR bytes (type and QoS matched as DDS matches them)."""
    activate()
    from rclpy import _standin

    from hato import graph, roles
    from hato.cli.up import _node_class

    _standin.SPIN_S = seconds
    err = io.StringIO()
    status, error, nodes = 0, None, []
    with contextlib.redirect_stderr(err):
        try:
            graph.init(args=[])
            ex = graph.executors.MultiThreadedExecutor()
            for spec in roles.build(role, roles.RoleOptions(**options)):
                nodes.append(_node_class(spec.module)(cli_args=spec.command("python")[3:]))
                ex.add_node(nodes[-1])
            try:
                ex.spin()
            except graph.executors.ExternalShutdownException:
                pass
            ex.shutdown()
        except BaseException as exc:  # noqa: BLE001
            status, error = 1, "".join(traceback.format_exception(exc))
        finally:
            for n in nodes:
                close = getattr(n, "close", None)
                if callable(close):
                    close()
                n.destroy_node()
            if graph.ok():
                graph.shutdown()
    return {"role": role, "options": options, "status": status, "error": error,
            "stderr": err.getvalue()[-20000:], "problems": list(_standin.PROBLEMS),
            "nodes": [n.report() for n in nodes]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--report", required=True)
    parser.add_argument("--factory")
    parser.add_argument("--role", help="run every node of this role (hato up's table)")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=JSON",
                        help="a role option, e.g. driver=\"sim\" or real_time=false")
    parser.add_argument("--inventory", action="store_true",
                        help="every role's nodes, topics and parameters (for hato.docs)")
    parser.add_argument("--graph", type=float, metavar="SECONDS",
                        help="with --role: run the role's nodes together in one process")
    parser.add_argument("module", nargs="?")
    parser.add_argument("args", nargs=argparse.REMAINDER)
    opts = parser.parse_args()
    if opts.inventory:
        report = inventory()
    elif opts.role:
        options = {k: json.loads(v) for k, _, v in (o.partition("=") for o in opts.option)}
        if opts.graph:
            report = run_graph(opts.role, options, opts.graph)
        else:
            report = {"role": opts.role, "options": options, "runs": run_role(opts.role, options)}
    else:
        report = run(opts.module, opts.args, opts.factory)
    Path(opts.report).write_text(json.dumps(report, indent=1, default=repr))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
