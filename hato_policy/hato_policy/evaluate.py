"""``hato eval sim``: success rates of deployed policies in simulation, as the paper's tables.

Each (checkpoint, aggregation mode) pair runs the ``deploy`` role of :mod:`hato.roles` (sim
bridge, inference server, policy node: separate processes, the same nodes as on the rig) and
plays N seeded trials through it: reset the sim to the trial's seed, let the policy act, and end
the trial at success (held 0.5 s, the sim's detector), at the task's time limit, or at a fault
(a node died). Seeds are disjoint from those the checkpoint was trained on; an overlap is refused
unless forced. Writes ``table.md`` (pickup and success counts like Table I), ``trials.json``
(every trial), ``results.png`` and, with ``--record``, one bag per trial.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from hato import rig, roles, topics
from hato.robot import ability_hand
from hato.stop_signals import popen_held

# Seconds of simulated time a trial may take: about twice the scripted demonstrations (the
# simulated handover takes 11-15 s to success, serving 19-23 s; the paper's human demonstrations:
# about 6 s for the handover, 20 s for stacking, 25 s pouring, 40 s serving). `--time-limit`
# overrides it.
TIME_LIMIT_S = {"slippery_handover": 30.0, "block_stacking": 45.0, "wine_pouring": 60.0,
                "steak_serving": 40.0}
DEFAULT_SEED_START = 10_000
READY_TIMEOUT_S = 180.0
CLOCKS = ("real", "lockstep")


@dataclass
class Trial:
    checkpoint: str
    aggregate: str
    seed: int
    pickup: bool = False
    success: bool = False
    end: str = ""  # success | time_limit | fault: ...
    sim_time: float = 0.0
    wall_time: float = 0.0
    chunks: int = 0
    refused: int = 0
    hold_steps: int = 0
    latency_s: float = float("nan")
    round_trips_s: list[float] = field(default_factory=list)  # every chunk's, in order
    bag: str = ""


@dataclass
class EvalPlan:
    checkpoints: list[str]
    aggregates: list[str]
    task: str
    seeds: list[int]
    init: str = "default"
    clock: str = "real"
    record: str = ""
    time_limit: float = 0.0
    server: str = "local"
    device: str = "auto"
    out: str = "eval"
    train_seeds: dict[str, list[int]] = field(default_factory=dict)
    obs_spec: dict[str, tuple[list[str], tuple[int, int]]] = field(default_factory=dict)
    # checkpoint -> the camera size the sim renders at: the size its training images were
    # recorded at (the policy node then resizes them exactly as the dataset builder did)
    render_size: dict[str, tuple[int, int]] = field(default_factory=dict)
    thumb: str = ""  # the sim hands' thumb model (empty: the rig's default)
    delay: int = 1  # lockstep: control steps from an observation to its chunk's use
    delay_samples: list[int] = field(default_factory=list)  # lockstep: delays drawn per chunk
    sampler: str = ""  # the server's sampler and step count (empty, 0: the checkpoint's)
    inference_steps: int = 0
    blend_steps: int = -1  # the policy node's chunk blending (-1: the node's default)
    # checkpoint -> model.prefix_steps (how ``auto`` resolves; absent: 0, the mean)
    prefix_steps: dict[str, int] = field(default_factory=dict)

    def combos(self) -> list[tuple[str, str]]:
        """(checkpoint, concrete aggregation mode) pairs, ``auto`` resolved per checkpoint."""
        from hato_policy.ensemble import execution_mode

        out: list[tuple[str, str]] = []
        for c in self.checkpoints:
            for a in self.aggregates:
                pair = (c, execution_mode(a, self.prefix_steps.get(c, 0)))
                if pair not in out:
                    out.append(pair)
        return out


# --- seeds ------------------------------------------------------------------------------------
def choose_seeds(n: int, train_seeds: set[int], start: int | None = None,
                 explicit: list[int] | None = None, force: bool = False) -> list[int]:
    """N trial seeds. Explicit or ``start``-based seeds that the checkpoint was trained on are
    refused unless ``force``; the default skips them."""
    if n < 1:
        raise ValueError(f"--trials must be at least 1, got {n}")
    if explicit:
        seeds = list(explicit)[:n]
        if len(seeds) < n:
            raise ValueError(f"--seeds gives {len(seeds)} seeds for {n} trials")
    elif start is not None:
        seeds = list(range(start, start + n))
    else:
        seeds, s = [], DEFAULT_SEED_START
        while len(seeds) < n:
            if s not in train_seeds:
                seeds.append(s)
            s += 1
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"trial seeds repeat: {seeds}")
    overlap = sorted(set(seeds) & train_seeds)
    if overlap and not force:
        raise ValueError(f"seeds {overlap[:10]}{' ...' if len(overlap) > 10 else ''} were used "
                         f"to train the checkpoint: evaluating on them measures memory, not "
                         f"skill (choose others, or --force)")
    return seeds


def checkpoint_info(path: str) -> tuple[list[int], str | None, tuple[list[str], tuple[int, int]],
                                        tuple[int, int] | None, int]:
    """(train_seeds, task, (obs_fields, image_size), recorded camera size or None,
    prefix_steps) of a checkpoint."""
    from hato_policy.runner import PolicyRunner

    runner = PolicyRunner.from_checkpoint(path, device="cpu")
    sizes = {tuple(int(v) for v in hw) for hw in runner.source_image_size.values()}
    recorded = sizes.pop() if len(sizes) == 1 else None
    return ([int(s) for s in runner.train_seeds], runner.task,
            (list(runner.obs_fields), tuple(runner.image_size)), recorded, runner.prefix_steps)


# --- one graph, many trials -------------------------------------------------------------------
class DeployGraph:
    """The deploy role's processes plus an in-process watcher that resets and observes."""

    def __init__(self, plan: EvalPlan, checkpoint: str, aggregate: str, log_dir: Path):
        self.plan, self.checkpoint, self.aggregate = plan, checkpoint, aggregate
        self.log_dir = log_dir
        self.procs: list[tuple[str, subprocess.Popen]] = []
        self.logs: list[Any] = []
        self.status: Any = None
        # episode -> simulated seconds at its first success status: the sim runs on between
        # the success and the moment this process reads it (the lockstep clock's status comes
        # with every tick), and the trial's time is the success's
        self.success_at: dict[int, float] = {}
        self.policy: dict[str, str] = {}
        self.server: dict[str, str] = {}
        self.recorder: Any = None
        self.round_trips: list[float] = []  # every chunk's round trip the status reported
        self._trips_seen = 0

    def specs(self) -> list[roles.NodeSpec]:
        p = self.plan
        opts = roles.RoleOptions(driver="sim", task=p.task, seed=p.seeds[0], init=p.init,
                                 **({"thumb": p.thumb} if p.thumb else {}),
                                 checkpoint=self.checkpoint, server=p.server,
                                 aggregate=self.aggregate, device=p.device,
                                 record=bool(p.record), output_dir=p.record or "data/bags",
                                 clock="lockstep" if p.clock == "lockstep" else "real_time",
                                 latency_steps=p.delay, latency_samples=tuple(p.delay_samples),
                                 blend_steps=p.blend_steps, sampler=p.sampler,
                                 inference_steps=p.inference_steps)
        return roles.build("deploy", opts)

    def _camera_params(self) -> dict[str, Any]:
        """Render only the cameras the checkpoint looks at (none: no rendering at all), at the
        size its training images were recorded at; every camera when recording."""
        spec = self.plan.obs_spec.get(self.checkpoint)
        if spec is None:
            return {}
        fields, (h, w) = spec
        h, w = self.plan.render_size.get(self.checkpoint, (h, w))
        size = {"camera_height": int(h), "camera_width": int(w)}
        if self.plan.record:
            return size
        cams = [c for c in rig.CAMERAS if f"rgb_{c}" in fields or f"depth_{c}" in fields]
        if not cams:
            return {"cameras": False}
        return {**size, "camera_names": cams,
                "publish_depth": any(f.startswith("depth_") for f in fields)}

    def __enter__(self) -> DeployGraph:
        from hato import graph
        from hato.graph.msgs import get_message

        self.log_dir.mkdir(parents=True, exist_ok=True)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        env.setdefault("MUJOCO_GL", "egl")
        try:
            for spec in self.specs():
                log = open(self.log_dir / f"{spec.name}.log", "w")  # noqa: SIM115
                self.logs.append(log)
                extra = self._camera_params() if spec.name == "sim_bridge" else None
                popen_held(spec.program(sys.executable, extra=extra),
                           keep=lambda p, name=spec.name: self.procs.append((name, p)),
                           env=env, stdout=log, stderr=subprocess.STDOUT)
            self._owns_graph = not graph.ok()
            if self._owns_graph:
                graph.init(args=[])
            self.node = graph.Node(f"eval_sim_{os.getpid()}")
            qos = graph.topic_qos
            self.node.create_subscription(get_message("hato_msgs/msg/TaskStatus"),
                                          topics.SIM_TASK_STATUS, self._on_status,
                                          qos(topics.SIM_TASK_STATUS))
            diag = get_message("diagnostic_msgs/msg/DiagnosticStatus")
            self.node.create_subscription(diag, topics.POLICY_STATUS, self._on_policy,
                                          qos(topics.POLICY_STATUS))
            self.node.create_subscription(diag, topics.POLICY_SERVER_STATUS, self._on_server,
                                          qos(topics.POLICY_SERVER_STATUS))
            self.SimReset = get_message("hato_msgs/msg/SimReset")
            self.pub_reset = self.node.create_publisher(self.SimReset, topics.SIM_RESET,
                                                        qos(topics.SIM_RESET))
            self.String = get_message("std_msgs/msg/String")
            self.pub_rec = self.node.create_publisher(self.String, topics.RECORDER_COMMAND,
                                                      qos(topics.RECORDER_COMMAND))
            self.ex = graph.executors.SingleThreadedExecutor()
            self.ex.add_node(self.node)
            self._wait_ready()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _on_status(self, msg: Any) -> None:
        self.status = msg
        if msg.success:
            self.success_at.setdefault(int(msg.episode), float(msg.elapsed))

    def _on_policy(self, msg: Any) -> None:
        self.policy = {kv.key: kv.value for kv in msg.values}
        total = _int(self.policy, "round_trips_total")
        recent = [float(x) for x in self.policy.get("round_trips_recent", "").split(",") if x]
        new = min(max(total - self._trips_seen, 0), len(recent))
        self.round_trips += recent[len(recent) - new:] if new else []
        self._trips_seen = total

    def _on_server(self, msg: Any) -> None:
        self.server = {kv.key: kv.value for kv in msg.values}

    def dead(self) -> str:
        for name, p in self.procs:
            if p.poll() is not None:
                return f"node {name} exited with status {p.returncode}"
        return ""

    def tail(self, lines: int = 15) -> str:
        out = []
        for f in self.logs:
            f.flush()
            text = Path(f.name).read_text(errors="replace").splitlines()[-lines:]
            out.append(f"--- {Path(f.name).name}\n" + "\n".join(text))
        return "\n".join(out)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=max(0.0, min(0.05, end - time.monotonic())))

    def _wait_ready(self) -> None:
        need_server = self.plan.server == "local"
        end = time.monotonic() + READY_TIMEOUT_S
        while time.monotonic() < end:
            self.spin(0.1)
            if self.dead():
                raise RuntimeError(f"{self.dead()} while starting:\n{self.tail()}")
            if self.status is not None and self.policy and (self.server or not need_server):
                return
        raise RuntimeError(f"the deploy graph did not come up in {READY_TIMEOUT_S:g} s:\n"
                           f"{self.tail()}")

    def trial(self, seed: int, time_limit: float) -> Trial:
        t = Trial(self.checkpoint, self.aggregate, seed)
        t0 = time.monotonic()
        before = dict(self.policy)
        trips_before = len(self.round_trips)
        episode = int(self.status.episode)
        msg = self.SimReset()
        msg.task, msg.seed, msg.init = self.plan.task, int(seed), self.plan.init
        deadline = time.monotonic() + 30.0
        while int(self.status.episode) == episode or int(self.status.seed) != seed:
            if time.monotonic() > deadline or self.dead():
                t.end = f"fault: reset to seed {seed} not seen ({self.dead() or 'timeout'})"
                return t
            self.pub_reset.publish(msg)
            self.spin(0.5)
        episode = int(self.status.episode)
        if self.plan.record:
            self._recorder("start")
        # lockstep runs at whatever speed the machine allows: give it more wall time
        wall_limit = time_limit * (20 if self.plan.clock == "lockstep" else 4) + 30.0
        while True:
            self.spin(0.05)
            s = self.status
            if int(s.episode) != episode:
                t.end = "fault: the sim was reset by something else"
                break
            t.pickup, t.success, t.sim_time = bool(s.pickup), bool(s.success), float(s.elapsed)
            if t.success:
                t.end = "success"
                t.sim_time = self.success_at.get(episode, t.sim_time)
                break
            if t.sim_time >= time_limit:
                t.end = "time_limit"
                break
            if self.dead():
                t.end = f"fault: {self.dead()}"
                break
            if time.monotonic() - t0 > wall_limit:
                t.end = f"fault: no progress ({t.sim_time:.1f} s simulated in {wall_limit:g} s)"
                break
        t.wall_time = time.monotonic() - t0
        if self.plan.record:
            self._recorder("stop " + json.dumps({"success": t.success}))
        after = self.policy
        for key in ("chunks", "refused"):
            setattr(t, key, _int(after, key) - _int(before, key))
        t.hold_steps = _int(after, "hold_steps") - _int(before, "hold_steps")
        t.latency_s = float(after.get("latency_s", "nan"))
        t.round_trips_s = [round(r, 4) for r in self.round_trips[trips_before:]]
        return t

    def _recorder(self, command: str) -> None:
        m = self.String()
        m.data = command
        self.pub_rec.publish(m)
        self.spin(0.3)

    def __exit__(self, *exc: Any) -> None:
        from hato import graph

        for _name, p in self.procs:
            if p.poll() is None:
                p.terminate()
        for _name, p in self.procs:
            try:
                p.wait(10.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5.0)
        for f in self.logs:
            f.close()
        node = getattr(self, "node", None)
        if node is not None:
            self.ex.shutdown()
            node.destroy_node()
        if getattr(self, "_owns_graph", False) and graph.ok():
            graph.shutdown()


def _int(values: dict[str, str], key: str) -> int:
    try:
        return int(float(values.get(key, "0")))
    except ValueError:
        return 0


# --- the whole evaluation ----------------------------------------------------------------------
def run_eval(plan: EvalPlan, progress: bool = True) -> list[Trial]:
    limit = plan.time_limit or TIME_LIMIT_S.get(plan.task, 30.0)
    out = Path(plan.out)
    out.mkdir(parents=True, exist_ok=True)
    trials: list[Trial] = []
    combos = plan.combos()
    bar = _progress(len(combos) * len(plan.seeds), progress)
    for k, (ckpt, agg) in enumerate(combos):
        log_dir = out / "logs" / f"{k:02d}_{Path(ckpt).name}_{agg}"
        pending = list(plan.seeds)
        while pending:
            with DeployGraph(plan, ckpt, agg, log_dir) as g:
                while pending:
                    seed = pending.pop(0)
                    t = g.trial(seed, limit)
                    trials.append(t)
                    bar(f"{Path(ckpt).name} {agg} seed {seed}: {t.end}")
                    write_results(plan, trials, limit)
                    if t.end.startswith("fault") and g.dead():
                        break  # a fresh graph for the remaining seeds
    return trials


def _progress(total: int, enabled: bool):
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        tqdm = None
    bar = tqdm(total=total, unit="trial", disable=not enabled) if tqdm else None

    def step(text: str) -> None:
        if bar is not None:
            bar.set_postfix_str(text)
            bar.update(1)

    return step


def summary_rows(trials: list[Trial]) -> list[dict[str, Any]]:
    rows: dict[tuple[str, str], dict[str, Any]] = {}
    for t in trials:
        r = rows.setdefault((t.checkpoint, t.aggregate), {
            "checkpoint": t.checkpoint, "aggregate": t.aggregate, "trials": 0, "pickup": 0,
            "success": 0, "faults": 0})
        r["trials"] += 1
        r["pickup"] += int(t.pickup)
        r["success"] += int(t.success)
        r["faults"] += int(t.end.startswith("fault"))
    return list(rows.values())


def table_markdown(plan: EvalPlan, trials: list[Trial], limit: float) -> str:
    seeds = plan.seeds
    head = (f"{plan.task}, init {plan.init}, clock {plan.clock}{_delay_text(plan)}, "
            f"{len(seeds)} trials per row "
            f"(seeds {seeds[0]}..{seeds[-1]}), time limit {limit:g} s"
            + "".join(f", cameras rendered at {h}x{w}" for h, w in set(plan.render_size.values())))
    lines = [head, "", "| checkpoint | aggregate | pickup | success | faults |",
             "|---|---|---|---|---|"]
    for r in summary_rows(trials):
        n = r["trials"]
        lines.append(f"| {Path(r['checkpoint']).name} | {r['aggregate']} | {r['pickup']}/{n} | "
                     f"{r['success']}/{n} | {r['faults']} |")
    return "\n".join(lines) + "\n"


def _delay_text(plan: EvalPlan) -> str:
    if plan.clock != "lockstep":
        return ""
    if plan.delay_samples:
        return f" (delay drawn from {len(plan.delay_samples)} measured round trips)"
    return f" (delay {plan.delay} step{'s' if plan.delay != 1 else ''})"


def load_delay_samples(path: str | Path, rate_hz: float = rig.CONTROL_RATE_HZ) -> list[int]:
    """Lockstep delays (steps) from a JSON of measured round trips (s): a list of seconds,
    ``{"round_trips_s": [...]}``, or a real-clock ``trials.json`` (every trial's round trips)."""
    from hato_policy.control import delay_steps

    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"--delay-file {path}: {e}") from e
    if isinstance(data, dict) and "trials" in data:
        trips = [r for t in data["trials"] for r in t.get("round_trips_s", [])]
    elif isinstance(data, dict):
        trips = data.get("round_trips_s", [])
    else:
        trips = data
    if not isinstance(trips, list) or not trips:
        raise ValueError(f"--delay-file {path}: no round trips (a list of seconds, "
                         '{"round_trips_s": [...]} or a trials.json with round_trips_s)')
    try:
        return delay_steps([float(r) for r in trips], rate_hz)
    except (TypeError, ValueError) as e:
        raise ValueError(f"--delay-file {path}: {e}") from e


def write_results(plan: EvalPlan, trials: list[Trial], limit: float) -> None:
    out = Path(plan.out)
    meta = {k: v for k, v in asdict(plan).items() if k not in ("train_seeds", "obs_spec")}
    data = {"plan": meta, "time_limit_s": limit, "summary": summary_rows(trials),
            "trials": [asdict(t) for t in trials]}
    tmp = out / "trials.json.tmp"
    tmp.write_text(json.dumps(data, indent=1, default=str))
    tmp.replace(out / "trials.json")
    (out / "table.md").write_text(table_markdown(plan, trials, limit))
    plot(plan, trials, out / "results.png")


def plot(plan: EvalPlan, trials: list[Trial], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = summary_rows(trials)
    labels = [f"{Path(r['checkpoint']).name}\n{r['aggregate']}" for r in rows]
    x = range(len(rows))
    fig, ax = plt.subplots(figsize=(max(4.0, 1.4 * len(rows) + 2), 3.6))
    ax.bar([i - 0.2 for i in x], [r["pickup"] / r["trials"] for r in rows], 0.4,
           label="pickup", color="#8fb8de")
    ax.bar([i + 0.2 for i in x], [r["success"] / r["trials"] for r in rows], 0.4,
           label="success", color="#2b6cb0")
    ax.set_xticks(list(x), labels, fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("fraction of trials")
    ax.set_title(f"{plan.task} ({plan.init}, clock {plan.clock}, {len(plan.seeds)} seeds)",
                 fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --- the command -------------------------------------------------------------------------------
def eval_sim(args: argparse.Namespace) -> int:
    from hato_policy.ensemble import AUTO, MODES

    for a in args.aggregate:
        if a != AUTO and a not in MODES:
            raise ValueError(f"--aggregate {a!r}: modes are {AUTO}, {', '.join(MODES)}")
    if args.clock not in CLOCKS:
        raise ValueError(f"--clock must be one of {CLOCKS}")
    train: dict[str, list[int]] = {}
    fields: dict[str, tuple[list[str], tuple[int, int]]] = {}
    render: dict[str, tuple[int, int]] = {}
    union: set[int] = set()
    prefix_steps: dict[str, int] = {}
    for c in args.checkpoint:
        seeds, task, fields[c], recorded, prefix_steps[c] = checkpoint_info(c)
        if args.render_size:
            render[c] = (int(args.render_size[0]), int(args.render_size[1]))
        elif recorded:
            render[c] = recorded
        else:
            print(f"hato eval sim: {c} does not say what size its training images were "
                  f"recorded at: rendering at the network size {fields[c][1]} (--render-size "
                  f"H W to choose)", file=sys.stderr)
        if task and task != args.task and not args.force:
            raise ValueError(f"checkpoint {c} was trained on {task!r}, not {args.task!r} "
                             f"(--force to evaluate anyway)")
        if not seeds:
            print(f"hato eval sim: {c} does not know its training seeds: overlap cannot be "
                  f"checked", file=sys.stderr)
        train[c] = seeds
        union |= set(seeds)
    n_trials = args.trials if args.trials is not None else len(args.seeds or []) or 10
    seeds = choose_seeds(n_trials, union, args.seed_start, args.seeds, args.force)
    delay, samples = _delay_options(args)
    plan = EvalPlan(list(args.checkpoint), list(args.aggregate), args.task, seeds, args.init,
                    args.clock, args.record or "", args.time_limit or 0.0, args.server,
                    args.device, args.out or f"eval/{args.task}", train, fields, render,
                    args.thumb or "", delay, samples, args.sampler or "",
                    args.inference_steps or 0, -1 if args.blend_steps is None
                    else args.blend_steps, prefix_steps)
    # The deploy graph is the evaluation's own: a ROS domain no other hato graph on this machine
    # holds (collections, demos, tests, another evaluation), so trials never hear each other.
    from hato.collect import claim_domain

    domain, lock = claim_domain()
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    try:
        trials = run_eval(plan, progress=not args.quiet)
    finally:
        os.close(lock)
    limit = plan.time_limit or TIME_LIMIT_S.get(plan.task, 30.0)
    print(table_markdown(plan, trials, limit))
    print(f"trials: {Path(plan.out) / 'trials.json'}, plot: {Path(plan.out) / 'results.png'}"
          + (f", bags: {plan.record}" if plan.record else ""))
    return 0


def _delay_options(args: argparse.Namespace) -> tuple[int, list[int]]:
    """--delay / --delay-file: the lockstep clock's modelled inference delay."""
    delay = 1 if args.delay is None else int(args.delay)
    if delay < 1:
        raise ValueError(f"--delay is at least 1 control step, got {delay}")
    if args.delay is not None and args.delay_file:
        raise ValueError("--delay and --delay-file exclude each other")
    samples = load_delay_samples(args.delay_file) if args.delay_file else []
    if (args.delay is not None or samples) and args.clock != "lockstep":
        raise ValueError("--delay and --delay-file model the inference time on the lockstep "
                         "clock (--clock lockstep); the real clock has its own")
    return delay, samples


def register_eval_sim(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sim", help="success rates of policies in simulation, through the deploy graph",
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", nargs="+", required=True,
                   help="one or more checkpoint directories (several: an ablation table)")
    p.add_argument("--task", default="slippery_handover", help="sim task")
    p.add_argument("--trials", type=int, default=None,
                   help="trials per checkpoint and mode (default 10, or as many as --seeds)")
    p.add_argument("--init", choices=["default", "rare"], default="default")
    p.add_argument("--thumb", choices=ability_hand.THUMB_MODELS,
                   help="the sim hands' thumb model, as the demonstrations were recorded with "
                        "(default the rig's; wine_pouring needs psyonic)")
    p.add_argument("--clock", choices=CLOCKS, default="real",
                   help="real: the sim runs in real time, so the model's latency costs what it "
                        "would on the rig (default); lockstep: the sim advances only once the "
                        "policy node answered each tick, each chunk is used --delay control "
                        "steps after its observation and predictions are seeded by step: "
                        "deterministic, independent of the machine's speed")
    p.add_argument("--delay", type=int, metavar="STEPS",
                   help="lockstep: each chunk is used STEPS control steps (at 10 Hz, 100 ms "
                        "each) after the observation it answers, one observation in flight, as "
                        "a server that takes that long would (default 1)")
    p.add_argument("--delay-file", metavar="JSON",
                   help="lockstep: each chunk's delay drawn from measured round trips: a JSON "
                        'list of seconds, {"round_trips_s": [...]}, or a real-clock '
                        "trials.json; seeded by the trial's seed and the step")
    p.add_argument("--sampler", choices=["ddpm", "ddim"],
                   help="the server's denoising sampler (default: the checkpoint's)")
    p.add_argument("--inference-steps", type=int, metavar="N",
                   help="the server's denoising steps (default: the checkpoint's)")
    p.add_argument("--aggregate", nargs="+", default=["auto"],
                   help="one or more of auto (the checkpoint's: inpaint for a policy trained "
                   "with a committed prefix, else mean), mean, exp, latest, open_loop, inpaint")
    p.add_argument("--blend-steps", type=int, metavar="K",
                   help="the policy node's blending: a chunk's jump from the executed plan is "
                   "given back over K steps (0: off; default: the node's)")
    p.add_argument("--record", metavar="DIR", help="record each trial as a bag in DIR")
    p.add_argument("--seed-start", type=int, help="seeds start, start+1, ... (default: from "
                   f"{DEFAULT_SEED_START}, skipping the training seeds)")
    p.add_argument("--seeds", type=int, nargs="+", help="explicit trial seeds")
    p.add_argument("--render-size", type=int, nargs=2, metavar=("H", "W"),
                   help="sim camera size (default: the size the checkpoint's training images "
                        "were recorded at; the policy node resizes as the dataset did)")
    p.add_argument("--force", action="store_true",
                   help="evaluate on training seeds or another task's checkpoint anyway")
    p.add_argument("--time-limit", type=float, help="seconds of sim time per trial "
                   f"(default per task: {TIME_LIMIT_S})")
    p.add_argument("--server", choices=["local", "none"], default="local",
                   help="local: an inference server process; none: synchronous, the model in "
                        "the policy node")
    p.add_argument("--device", default="auto", help="torch device of the model")
    p.add_argument("--out", help="output directory (default eval/<task>)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=eval_sim)
