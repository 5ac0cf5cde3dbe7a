"""The generated parts of README.md and docs/architecture.md, from the code itself.

    python -m hato.docs --check     # exit 1 and name what is stale
    python -m hato.docs --write     # rewrite the generated sections in place
    hato docs --check | --write     # the same

What is generated: the roles table and one Mermaid diagram of the node graph per role (README),
the topic table (``hato.topics``), the roles with their nodes and the parameters of every node
program (docs/architecture.md). Node topics and parameters come from running every node of every
role on the rclpy stand-in of the test suite (``tests/rclpy_jazzy/harness.py --inventory``): what a
node declares and creates, not what a comment says it does. A generated section sits between
``<!-- BEGIN generated: NAME -->`` and ``<!-- END generated: NAME -->``; text outside is kept.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
HARNESS = REPO / "tests" / "rclpy_jazzy" / "harness.py"
COMMAND = "python -m hato.docs --write"
BUILTIN_PARAMETERS = ("use_sim_time", "start_type_description_service")
MAX_EDGE_TOPICS = 5  # an edge with more topics is labelled with their count


def inventory() -> dict:
    """Every role's nodes with their topics and every program's parameters (see module doc)."""
    if not HARNESS.is_file():
        raise FileNotFoundError(f"{HARNESS} is missing: the docs are generated in a source "
                                "checkout of hato")
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / "inventory.json"
        env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
        out = subprocess.run([sys.executable, str(HARNESS), "--report", str(report),
                              "--inventory"], cwd=tmp, capture_output=True, text=True,
                             timeout=600, env=env)
        if out.returncode != 0:
            raise RuntimeError(f"the node inventory failed:\n{out.stderr[-3000:]}")
        return json.loads(report.read_text())


# --- Mermaid ----------------------------------------------------------------------------------

def _label(topic_names: list[str]) -> str:
    """The topics of one edge; per-camera names folded into ``/cameras/*/...``, and a count when
    there are still too many to read."""
    folded = sorted({_generic_camera(t) for t in topic_names})
    if len(folded) > MAX_EDGE_TOPICS:
        return f"{len(topic_names)} topics"
    return "<br/>".join(folded)


def _generic_camera(topic: str) -> str:
    from hato import rig

    for cam in rig.CAMERAS:  # "*", not "<camera>": Mermaid labels are HTML
        topic = topic.replace(f"/{cam}/", "/*/")
    return topic


def mermaid(nodes: list[dict]) -> str:
    """A flowchart of one role: an edge from publisher to subscriber per topic they share;
    topics the role subscribes to but nobody in it publishes come from outside."""
    publishers: dict[str, list[str]] = {}
    for n in nodes:
        for t in n["publishers"]:
            publishers.setdefault(t, []).append(n["name"])
    edges: dict[tuple[str, str], list[str]] = {}
    for n in nodes:
        for t in n["subscriptions"]:
            for src in publishers.get(t, ["outside"]):
                if src != n["name"]:
                    edges.setdefault((src, n["name"]), []).append(t)
    lines = ["```mermaid", "flowchart LR"]
    if any(src == "outside" for src, _ in edges):
        lines.append('  outside(["hato CLI, other roles, other hosts"])')
    for n in nodes:
        lines.append(f'  {n["name"]}["{n["name"]}<br/>{n["module"]}"]')
    for (src, dst), names in sorted(edges.items()):
        lines.append(f'  {src} -->|"{_label(sorted(names))}"| {dst}')
    lines.append("```")
    return "\n".join(lines)


def role_graphs(inv: dict) -> str:
    parts = []
    for key, nodes in inv["roles"].items():
        role, driver = key.split(":")
        if driver == "hw" and role != "teleop":
            continue  # the other roles swap the rig exactly as teleop does
        title = f"`hato up {role}`" + (" --driver hw" if driver == "hw" else "")
        parts.append(f"#### {title}\n\n{mermaid(nodes)}")
    return "\n\n".join(parts)


def roles_table(inv: dict) -> str:
    lines = ["| role | what it runs | nodes (`--driver sim`) |", "|---|---|---|"]
    for role, doc in inv["descriptions"].items():
        nodes = inv["roles"].get(f"{role}:sim") or inv["roles"].get(f"{role}:hw") or []
        names = ", ".join(f"`{n['name']}`" for n in nodes)
        lines.append(f"| `{role}` | {doc} | {names} |")
    return "\n".join(lines)


# --- parameters -------------------------------------------------------------------------------

def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "`true`" if v else "`false`"
    if isinstance(v, str):
        return f'`"{v}"`' if v else '`""`'
    if isinstance(v, list):
        return "`[" + ", ".join(_value(x).strip("`") for x in v) + "]`"
    return f"`{v!r}`"


def _when(row: dict, runs: list[dict]) -> str:
    """The parameter values of the runs that declared ``row``, when not every run did."""
    if len(row["when"]) == len(runs):
        return ""
    varying = {k for r in runs for k in r if len({json.dumps(x.get(k)) for x in runs if k in x}) > 1}
    values = sorted({f"{k}={r[k]}" for r in row["when"] for k in varying if k in r})
    return ", ".join(values)


def parameters_section(inv: dict) -> str:
    out = []
    for module in sorted(inv["parameters"]):
        entry = inv["parameters"][module]
        rows = [r for r in entry["rows"] if r["name"] not in BUILTIN_PARAMETERS]
        if not rows:
            continue
        conditional = any(_when(r, entry["runs"]) for r in rows)
        head = "| parameter | type | default | " + ("only with | " if conditional else "") + "what |"
        lines = [f"#### `{module}`", "", head,
                 "|---|---|---|" + ("---|" if conditional else "") + "---|"]
        for r in rows:
            cells = [f"`{r['name']}`", r["type"].lower(), _value(r["default"])]
            if conditional:
                cells.append(_when(r, entry["runs"]))
            cells.append(r["description"].replace("|", "\\|").replace("\n", " "))
            lines.append("| " + " | ".join(cells) + " |")
        out.append("\n".join(lines))
    note = ("Every node also has rclpy's own `use_sim_time` (follow `/clock`) and "
            "`start_type_description_service`. Defaults that depend on `side` or `camera` are "
            "shown for the first of them (left, left_wrist).")
    return "\n\n".join(out) + "\n\n" + note


def _generic(topic: str) -> str:
    """A topic name with the side or camera replaced by a placeholder."""
    from hato import rig

    for cam in rig.CAMERAS:
        topic = topic.replace(f"/{cam}/", "/<camera>/")
    for side in rig.SIDES:
        topic = topic.replace(f"/{side}_", "/<side>_").replace(f"/{side}/", "/<side>/")
    return topic


def interfaces_section(inv: dict) -> str:
    """Per node program: the node names the roles give it and the topics it uses."""
    programs: dict[str, dict[str, set[str]]] = {}
    for nodes in inv["roles"].values():
        for n in nodes:
            entry = programs.setdefault(n["module"], {"names": set(), "pub": set(), "sub": set()})
            entry["names"].add(n["name"])
            entry["pub"] |= {_generic(t) for t in n["publishers"]}
            entry["sub"] |= {_generic(t) for t in n["subscriptions"]}
    lines = ["| program | nodes in the roles | publishes | subscribes |", "|---|---|---|---|"]
    for module, e in sorted(programs.items()):
        def cell(items: set[str]) -> str:
            return "<br>".join(f"`{t}`" for t in sorted(items)) or "-"

        lines.append(f"| `{module}` | {', '.join(sorted(e['names']))} | {cell(e['pub'])} | "
                     f"{cell(e['sub'])} |")
    return "\n".join(lines)


# --- files ------------------------------------------------------------------------------------

def sections(inv: dict | None = None) -> dict[str, dict[str, str]]:
    """file (relative to the repository) -> section name -> generated Markdown."""
    from hato import topics

    inv = inventory() if inv is None else inv
    return {
        "README.md": {"roles": roles_table(inv), "graphs": role_graphs(inv)},
        "docs/architecture.md": {"topics": topics.markdown_table(),
                                 "interfaces": interfaces_section(inv),
                                 "parameters": parameters_section(inv)},
    }


def _markers(name: str) -> tuple[str, str]:
    return (f"<!-- BEGIN generated: {name} ({COMMAND}) -->", f"<!-- END generated: {name} -->")


def render(text: str, name: str, body: str, path: str = "") -> str:
    begin, end = _markers(name)
    pattern = re.compile(re.escape(begin) + r"\n.*?" + re.escape(end), re.S)
    if not pattern.search(text):
        raise ValueError(f"{path or 'the file'} has no generated section {name!r}: add the lines "
                         f"{begin!r} and {end!r} where it belongs")
    return pattern.sub(lambda _m: f"{begin}\n{body}\n{end}", text, count=1)


def stale(root: Path = REPO, inv: dict | None = None) -> dict[str, str]:
    """path -> the text it should have, for every file whose generated sections differ."""
    out = {}
    for rel, parts in sections(inv).items():
        path = root / rel
        text = path.read_text()
        new = text
        for name, body in parts.items():
            new = render(new, name, body, rel)
        if new != text:
            out[rel] = new
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m hato.docs", description=__doc__.splitlines()[0])
    _add_arguments(parser)
    return run(parser.parse_args(argv))


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--check", action="store_true", help="exit 1 when a generated section is stale")
    mode.add_argument("--write", action="store_true", help="rewrite the generated sections")


def run(args: argparse.Namespace) -> int:
    changed = stale()
    if args.write:
        for rel, text in changed.items():
            (REPO / rel).write_text(text)
            print(f"hato docs: rewrote {rel}")
        if not changed:
            print("hato docs: up to date")
        return 0
    if changed:
        print(f"hato docs: stale generated sections in {', '.join(sorted(changed))}; "
              f"run `{COMMAND}`", file=sys.stderr)
        return 1
    print("hato docs: up to date")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("docs", help="check or rewrite the generated parts of the docs",
                              description=__doc__.split("\n\n")[0])
    _add_arguments(p)
    p.set_defaults(func=run)


if __name__ == "__main__":
    raise SystemExit(main())
