"""Scripted demonstrations at scale: record graphs that each play many seeds, run in parallel.

A *record graph* is the ``record`` role (sim bridge, scripted operator through the Quest reader,
IK arm and hand controllers, recorder) started as one ``hato up`` process on a ROS domain of its
own. An :class:`EpisodeDriver` node on the same domain plays episodes on it: reset the sim to a
seed, start the recorder, let the scripted operator work until the task succeeds (and a little
after) or times out, then save the bag or discard it.

:func:`collect` runs ``jobs`` workers, each a process with its own record graph and domain, over
the seeds not yet done (the ledger ``collect.jsonl`` in the output folder and the bags found
there say which are done, so an interrupted collection resumes where it stopped). Workers report
one JSON line per episode on stdout; the parent keeps the ledger and the progress bar.
"""

from __future__ import annotations

import argparse
import fcntl
import json
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from hato import roles, topics
from hato.robot import ability_hand
from hato.stop_signals import stop_signals_held

LEDGER = "collect.jsonl"
# How long a worker waits for its record graph to stop, and the parent for a worker: the
# recorder's own stop grace (it finishes the open bag) and a margin for the other nodes.
STOP_WAIT_S = roles.RECORDER_STOP_GRACE_S + 30.0
KEEP = ("success", "all")
# Domains for demos and collections (the test suite takes 120-230), claimed with a file lock.
DOMAINS = (*range(100, 120), *range(60, 100))


@dataclass
class EpisodeOutcome:
    seed: int
    success: bool
    pickup: bool
    sim_seconds: float
    kept: bool
    bag: str  # the saved bag's folder ('' when discarded)


def claim_domain(candidates=DOMAINS) -> tuple[int, int]:
    """A ROS domain id no other hato graph on this machine holds (id, lock fd): demos,
    collections and the test suite all claim theirs here, each from its own range."""
    lock_dir = Path(tempfile.gettempdir()) / "hato-domains"
    lock_dir.mkdir(exist_ok=True)
    for dom in candidates:
        fd = os.open(lock_dir / f"{dom}.lock", os.O_CREAT | os.O_RDWR)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return dom, fd
        except BlockingIOError:
            os.close(fd)
    raise RuntimeError(f"no free ROS domain id among the {len(candidates)} candidates")


class EpisodeDriver:
    """A node that resets the sim, drives the recorder and watches the task status."""

    def __init__(self, name: str = "hato_episode_driver") -> None:
        from hato import graph
        from hato.graph.msgs import get_message

        self.graph = graph
        self.node = graph.Node(name)
        self.String = get_message("std_msgs/msg/String")
        self.SimReset = get_message("hato_msgs/msg/SimReset")
        self.status: Any = None
        self.recorder: Any = None
        self.sim_ns = 0
        q = graph.topic_qos
        self.reset_pub = self.node.create_publisher(self.SimReset, topics.SIM_RESET,
                                                    q(topics.SIM_RESET))
        self.cmd_pub = self.node.create_publisher(self.String, topics.RECORDER_COMMAND,
                                                  q(topics.RECORDER_COMMAND))
        self.node.create_subscription(get_message("hato_msgs/msg/TaskStatus"),
                                      topics.SIM_TASK_STATUS, self._on_status,
                                      q(topics.SIM_TASK_STATUS))
        self.node.create_subscription(get_message("hato_msgs/msg/RecorderStatus"),
                                      topics.RECORDER_STATUS, self._on_recorder,
                                      q(topics.RECORDER_STATUS))
        self.node.create_subscription(get_message("rosgraph_msgs/msg/Clock"), topics.CLOCK,
                                      self._on_clock, 1)
        self.ex = graph.executors.SingleThreadedExecutor()
        self.ex.add_node(self.node)

    def _on_status(self, msg: Any) -> None:
        self.status = msg

    def _on_recorder(self, msg: Any) -> None:
        self.recorder = msg

    def _on_clock(self, msg: Any) -> None:
        self.sim_ns = int(msg.clock.sec) * 1_000_000_000 + int(msg.clock.nanosec)

    @property
    def sim_time(self) -> float:
        return self.sim_ns / 1e9

    def wait(self, predicate, timeout: float, what: str) -> None:
        if not self.graph.spin_until(self.ex, predicate, timeout):
            raise RuntimeError(f"timed out after {timeout:g} s waiting for {what}")

    def wait_sending(self, send, predicate, timeout: float, what: str, every: float = 2.0) -> None:
        """Send, then send again every ``every`` seconds until ``predicate()``: a request made
        before the other side has discovered this node would otherwise be lost (each request
        here is safe to repeat)."""
        deadline = time.monotonic() + timeout
        while True:
            send()
            left = deadline - time.monotonic()
            if self.graph.spin_until(self.ex, predicate, min(every, max(left, 0.0))):
                return
            if time.monotonic() >= deadline:
                raise RuntimeError(f"timed out after {timeout:g} s waiting for {what}")

    def command(self, **fields: Any) -> None:
        msg = self.String()
        msg.data = json.dumps(fields)
        self.cmd_pub.publish(msg)

    def wait_ready(self, timeout: float = 120.0) -> None:
        self.wait(lambda: self.status is not None and self.recorder is not None, timeout,
                  "the sim bridge and the recorder to come up")

    def play(self, task: str, seed: int, init: str = "default", timeout: float = 40.0,
             settle: float = 1.0, keep_failed: bool = True, wall_timeout: float = 600.0,
             alive=lambda: True) -> EpisodeOutcome:
        """One episode: reset to ``seed``, record until success + ``settle`` simulated seconds
        or ``timeout``, then save it (a failure only with ``keep_failed``) or discard it."""
        before = self.status.episode
        msg = self.SimReset()
        msg.task, msg.seed, msg.init = task, int(seed), init
        self.wait_sending(lambda: self.reset_pub.publish(msg),
                          lambda: self.status.episode != before and self.status.seed == seed,
                          120.0, f"the sim to reset to seed {seed}", every=5.0)
        saved, dropped = self.recorder.episodes_saved, self.recorder.episodes_discarded
        self.wait_sending(lambda: self.command(command="start", task=task, seed=int(seed)),
                          lambda: self.recorder.recording, 60.0, "the recorder to start")
        start, wall0 = self.sim_time, time.monotonic()
        episode = self.status.episode
        succeeded_at = None
        while True:
            self.ex.spin_once(timeout_sec=0.05)
            st = self.status
            if st.episode != episode:  # the sim restarted the episode (it diverged): failed
                break
            if st.success and succeeded_at is None:
                succeeded_at = self.sim_time
            if succeeded_at is not None and self.sim_time - succeeded_at >= settle:
                break
            if self.sim_time - start > timeout:
                break
            if time.monotonic() - wall0 > wall_timeout or not alive():
                raise RuntimeError(f"seed {seed}: the record graph stopped answering "
                                   f"({self.sim_time - start:.1f} s simulated)")
        success = succeeded_at is not None
        keep = success or keep_failed
        if keep:
            self.wait_sending(lambda: self.command(command="stop", success=success),
                              lambda: not self.recorder.recording, 60.0, "the recorder to stop")
            self.wait(lambda: self.recorder.episodes_saved > saved, 120.0, "the episode bag")
        else:
            self.wait_sending(lambda: self.command(command="discard"),
                              lambda: self.recorder.episodes_discarded > dropped, 60.0,
                              "the discard")
        return EpisodeOutcome(int(seed), success, bool(st.pickup), round(self.sim_time - start, 2),
                              keep, self.recorder.path if keep else "")

    def close(self) -> None:
        self.ex.shutdown()
        self.node.destroy_node()


class RecordGraph:
    """The record role as one supervised ``hato up`` process, its output in ``log``."""

    def __init__(self, task: str, init: str, bags_dir: Path, log: Path, clock: str = "lockstep",
                 camera_height: int = 240, camera_width: int = 320, env: dict | None = None,
                 thumb: str = ability_hand.RIG_THUMB):
        self.cmd = [sys.executable, "-m", "hato.cli.main", "up", "record", "--driver", "sim",
                    "--task", task, "--init", init, "--thumb", thumb, "--source", "scripted",
                    "--clock", clock, "--exit-with-parent",
                    "--output-dir", str(bags_dir),
                    "-p", f"sim_bridge:camera_height:={camera_height}",
                    "-p", f"sim_bridge:camera_width:={camera_width}"]
        self.log_path, self.env = log, env
        self.proc: subprocess.Popen | None = None

    def __enter__(self) -> RecordGraph:
        self._log = open(self.log_path, "w")  # noqa: SIM115 - closed in __exit__
        # A process group of its own: a terminal's Ctrl-C reaches the worker, which stops the
        # graph in order (the recorder finishes its bag), and what is left can be swept.
        self.proc = subprocess.Popen(self.cmd, stdout=self._log, stderr=subprocess.STDOUT,
                                     env=self.env, process_group=0)
        return self

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def last_words(self) -> str:
        """The graph's fatal lines (a node that could not start says why), else its log path."""
        f = getattr(self, "_log", None)
        if f is not None and not f.closed:
            f.flush()
        lines = [ln for ln in self.log_path.read_text(errors="replace").splitlines()
                 if "FATAL" in ln or "ERROR" in ln or "error" in ln]
        return "; ".join(lines[-3:]) or f"see {self.log_path}"

    def __exit__(self, *exc) -> None:
        """Stop ``hato up`` (SIGTERM: each node gets its grace), then kill whatever of its group
        is left; a stop signal meanwhile waits (it would cut this short and leave the graph
        running, answering the next collect on this domain)."""
        with stop_signals_held():
            try:
                if self.alive():
                    self.proc.send_signal(signal.SIGTERM)
                    try:
                        self.proc.wait(timeout=STOP_WAIT_S)
                    except subprocess.TimeoutExpired:
                        self.proc.kill()
                        self.proc.wait()
            finally:
                try:
                    os.killpg(self.proc.pid, signal.SIGKILL)
                except (ProcessLookupError, PermissionError):
                    pass  # the group is empty: every node ended
                self._log.close()


# --- which seeds are done -----------------------------------------------------------------------

def read_ledger(out: Path) -> dict[int, dict[str, Any]]:
    """Seeds finished in earlier runs (seed -> its ledger row)."""
    rows: dict[int, dict[str, Any]] = {}
    path = out / LEDGER
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                row = json.loads(line)
                rows[int(row["seed"])] = row
            except (ValueError, KeyError, TypeError):
                continue  # a line cut short by an interruption
    return rows


def reconcile(out: Path, task: str, init: str, ledger: dict[int, dict[str, Any]]) -> None:
    """Bring the ledger and the bags in line after an interruption: a finished bag (complete and
    marked on stop) of a seed the ledger lacks joins it; one cut short (saved at shutdown, never
    marked, or incomplete) moves to ``interrupted/`` and its seed runs again."""
    from hato.data import bags as bag_tools

    bags_dir = out / "bags"
    if not bags_dir.is_dir():
        return
    for path in bag_tools.find_bags([bags_dir]):
        meta = bag_tools.episode_metadata(path)
        done = (meta is not None and meta.complete and meta.seed is not None
                and meta.success_marked is not None)
        if done and meta.task == task and (meta.init or "default") == init:
            if meta.seed not in ledger:
                row = {"seed": int(meta.seed), "task": task, "init": init,
                       "success": bool(meta.success), "kept": True, "bag": str(path)}
                ledger[int(meta.seed)] = row
                append_ledger(out, row)
        elif not done:
            dest = out / "interrupted"
            dest.mkdir(exist_ok=True)
            shutil.move(str(path), str(dest / path.name))
    for seed, row in list(ledger.items()):  # a kept bag that is gone: record it again
        if row.get("kept") and row.get("bag") and not Path(row["bag"]).exists():
            del ledger[seed]


def append_ledger(out: Path, row: dict[str, Any]) -> None:
    with open(out / LEDGER, "a") as f:
        f.write(json.dumps(row) + "\n")
        f.flush()
        os.fsync(f.fileno())


# --- a worker: one record graph, many seeds -----------------------------------------------------

def worker(args: argparse.Namespace) -> int:
    """Play ``args.seeds`` on a record graph of this worker's own; one JSON line per episode."""
    from hato import graph

    stopping: list[int] = []

    def on_stop(signum, _frame):
        # Unwind once: the record graph is stopped on the way out. A Ctrl-C reaches this worker
        # and its parent together, and the parent then sends SIGTERM; that second stop must not
        # interrupt the first one's shutdown of the graph.
        if not stopping:
            stopping.append(signum)
            raise SystemExit(128 + signum)

    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, on_stop)
    out = Path(args.out)
    dom, fd = claim_domain()
    env = dict(os.environ, ROS_DOMAIN_ID=str(dom), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    os.environ.update(env)
    seeds = [int(s) for s in args.seeds.split(",") if s]
    log = out / "logs" / f"worker{args.worker}_domain{dom}.log"
    driver = None
    g = RecordGraph(args.task, args.init, out / "bags", log, args.clock, args.camera_height,
                    args.camera_width, env, args.thumb)
    try:
        with g:
            graph.init(args=[], domain_id=dom)
            driver = EpisodeDriver(f"hato_collect_{args.worker}")
            driver.graph.spin_until(driver.ex, lambda: driver.status is not None and
                                    driver.recorder is not None or not g.alive(), 120.0)
            if not g.alive():
                raise RuntimeError(f"the record graph exited: {g.last_words()}")
            driver.wait_ready()
            for seed in seeds:
                if not g.alive():
                    raise RuntimeError(f"the record graph exited: {g.last_words()}")
                r = driver.play(args.task, seed, args.init, args.episode_timeout, args.settle,
                                keep_failed=args.keep == "all", alive=g.alive)
                print(json.dumps({"event": "episode", **asdict(r)}), flush=True)
    except Exception as e:  # noqa: BLE001 - reported to the parent, which decides
        why = g.last_words() if log.is_file() else ""
        print(json.dumps({"event": "error", "worker": args.worker,
                          "message": f"{e}; {why} (log: {log})"}), flush=True)
        return 1
    finally:
        if driver is not None:
            driver.close()
        if graph.ok():
            graph.shutdown()
        os.close(fd)
    return 0


# --- the parent: seeds, workers, progress -------------------------------------------------------

def collect(task: str, episodes: int, out: Path, jobs: int = 1, init: str = "default",
            keep: str = "success", first_seed: int = 0, clock: str = "lockstep",
            episode_timeout: float = 40.0, settle: float = 1.0, camera_height: int = 240,
            camera_width: int = 320, progress: bool = True,
            thumb: str = ability_hand.RIG_THUMB) -> dict[str, Any]:
    """Record seeds ``first_seed .. first_seed + episodes - 1`` (those not done yet) with
    ``jobs`` parallel record graphs (the sim hands with the ``thumb`` model); returns the summary
    over all of them."""
    from tqdm import tqdm

    if keep not in KEEP:
        raise ValueError(f"keep must be one of {KEEP}, got {keep!r}")
    if episodes < 1 or jobs < 1:
        raise ValueError("episodes and jobs must be at least 1")
    out = out.resolve()
    (out / "bags").mkdir(parents=True, exist_ok=True)
    (out / "logs").mkdir(exist_ok=True)
    t0 = time.monotonic()
    ledger = read_ledger(out)
    reconcile(out, task, init, ledger)
    seeds = range(first_seed, first_seed + episodes)
    todo = [s for s in seeds if s not in ledger]
    jobs = max(1, min(jobs, len(todo))) if todo else 0
    procs = []
    for j in range(jobs):
        part = todo[j::jobs]
        cmd = [sys.executable, "-m", "hato.collect", "--worker", str(j), "--task", task,
               "--init", init, "--seeds", ",".join(map(str, part)), "--out", str(out),
               "--keep", keep, "--clock", clock, "--episode-timeout", str(episode_timeout),
               "--settle", str(settle), "--camera-height", str(camera_height),
               "--camera-width", str(camera_width), "--thumb", thumb]
        procs.append(subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, bufsize=1))
    errors: list[str] = []
    done_before = sum(1 for s in seeds if s in ledger)
    bar = tqdm(total=len(todo), desc=f"collecting {task} ({init})", unit="episode",
               disable=not progress)
    ok = sum(1 for s in seeds if ledger.get(s, {}).get("success"))
    bar.set_postfix(successes=ok)
    try:
        open_pipes = {p.stdout.fileno(): p for p in procs}
        while open_pipes:
            ready, _, _ = select.select(list(open_pipes), [], [], 1.0)
            for fdn in ready:
                p = open_pipes[fdn]
                line = p.stdout.readline()
                if not line:
                    del open_pipes[fdn]
                    continue
                try:
                    ev = json.loads(line)
                except ValueError:
                    continue
                if ev.get("event") == "episode":
                    row = {"seed": ev["seed"], "task": task, "init": init,
                           "success": ev["success"], "pickup": ev["pickup"],
                           "sim_seconds": ev["sim_seconds"], "kept": ev["kept"],
                           "bag": ev["bag"]}
                    ledger[int(ev["seed"])] = row
                    append_ledger(out, row)
                    ok += bool(ev["success"])
                    bar.set_postfix(successes=ok, refresh=False)
                    bar.update(1)
                elif ev.get("event") == "error":
                    errors.append(ev["message"])
    finally:
        bar.close()
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=STOP_WAIT_S + 30.0)
            except subprocess.TimeoutExpired:
                p.kill()  # its graph notices (--exit-with-parent) and stops
                p.wait()
    if errors:
        raise RuntimeError("; ".join(errors))
    rows = [ledger[s] for s in seeds if s in ledger]
    return {"task": task, "init": init, "episodes": len(rows),
            "successes": sum(bool(r["success"]) for r in rows),
            "kept": sum(bool(r.get("kept")) for r in rows),
            "recorded_now": len(rows) - done_before, "jobs": jobs,
            "seconds": round(time.monotonic() - t0, 1), "out": str(out)}


def _worker_main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m hato.collect", description="one collect worker "
                                "(started by `hato collect`)")
    p.add_argument("--worker", type=int, required=True)
    p.add_argument("--task", required=True)
    p.add_argument("--init", default="default")
    p.add_argument("--seeds", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--keep", choices=KEEP, default="success")
    p.add_argument("--clock", default="lockstep")
    p.add_argument("--episode-timeout", type=float, default=40.0)
    p.add_argument("--settle", type=float, default=1.0)
    p.add_argument("--camera-height", type=int, default=240)
    p.add_argument("--camera-width", type=int, default=320)
    p.add_argument("--thumb", default=ability_hand.RIG_THUMB)
    return worker(p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(_worker_main())
