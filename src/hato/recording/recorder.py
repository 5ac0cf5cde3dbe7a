"""The recorder's logic without middleware: episode control, metadata, buttons and commands.

The node hands every received message to :meth:`Recorder.on_message` (serialized bytes and a
receive timestamp) and decoded control inputs to :meth:`on_controller`, :meth:`on_command` and
:meth:`on_task_status`; this class decides when an episode starts, ends or is thrown away.
"""

from __future__ import annotations

import json
import logging
import re
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hato.recording.episode import EpisodeMetadata
from hato.recording.writer import EpisodeWriter, RecordedTopic

log = logging.getLogger(__name__)

ACTIONS = ("start", "stop", "start_stop", "discard")
BUTTONS = ("primary", "secondary", "thumbstick_pressed", "trigger_pressed", "grip_pressed")


@dataclass(frozen=True)
class ButtonBinding:
    side: str
    button: str
    action: str


def parse_button_map(text: str) -> list[ButtonBinding]:
    """``"start_stop:right.primary, discard:right.secondary"`` -> bindings ('' disables)."""
    out: list[ButtonBinding] = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        m = re.fullmatch(r"(\w+)\s*:\s*(left|right)\.(\w+)", part)
        if not m:
            raise ValueError(f"button mapping entry {part!r} is not 'action:side.button'")
        action, side, button = m.groups()
        if action not in ACTIONS:
            raise ValueError(f"button mapping: unknown action {action!r} (one of {ACTIONS})")
        if button not in BUTTONS:
            raise ValueError(f"button mapping: unknown button {button!r} (one of {BUTTONS})")
        out.append(ButtonBinding(side, button, action))
    seen = [(b.side, b.button) for b in out]
    if len(seen) != len(set(seen)):
        raise ValueError("button mapping binds one button to two actions")
    return out


def parse_command(text: str) -> tuple[str, dict[str, Any]]:
    """``"stop"``, ``'stop {"success": true}'`` or ``'{"command": "stop", ...}'``."""
    text = text.strip()
    if text.startswith("{"):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"recorder command is not valid JSON: {e}") from e
        if not isinstance(data, dict) or "command" not in data:
            raise ValueError("a JSON recorder command needs a 'command' key")
        cmd = str(data.pop("command"))
        extra = data
    else:
        cmd, _, rest = text.partition(" ")
        extra = {}
        if rest.strip():
            try:
                extra = json.loads(rest)
            except json.JSONDecodeError as e:
                raise ValueError(f"recorder command metadata is not valid JSON: {e}") from e
            if not isinstance(extra, dict):
                raise ValueError("recorder command metadata must be a JSON object")
    if cmd not in ("start", "stop", "discard"):
        raise ValueError(f"unknown recorder command {cmd!r}; expected start, stop or discard")
    return cmd, extra


class Recorder:
    """Owns at most one open :class:`EpisodeWriter` and the counters the status reports."""

    def __init__(
        self,
        output_dir: Path | str,
        topics: Sequence[RecordedTopic],
        writer_options: dict[str, Any] | None = None,
        *,
        operator: str = "",
        button_map: str = "start_stop:right.primary,discard:right.secondary",
        clock_ns: Callable[[], int] = time.time_ns,
        typestore: Any = None,
        on_change: Callable[[], None] | None = None,
        background_close: bool = False,
    ) -> None:
        self.output_dir = Path(output_dir)
        self.topics = list(topics)
        self.writer_options = dict(writer_options or {})
        self.operator = operator
        self.bindings = parse_button_map(button_map)
        self.clock_ns = clock_ns
        self.typestore = typestore
        self.on_change = on_change or (lambda: None)
        self.background_close = background_close
        self._closing: list[threading.Thread] = []
        self._lock = threading.RLock()
        self.writer: EpisodeWriter | None = None
        self.episodes_saved = 0
        self.episodes_discarded = 0
        self.last_error = ""
        self.last_path = ""
        self.task_status: dict[str, Any] = {}
        self._pressed: dict[tuple[str, str], bool] = {}
        self._success_seen = False
        self._pickup_seen = False
        self._counter = 0
        self._closed_messages = 0
        self._closed_drops = 0

    # --- state -----------------------------------------------------------------------------
    @property
    def recording(self) -> bool:
        return self.writer is not None

    def status(self) -> dict[str, Any]:
        w = self.writer
        return {
            "recording": w is not None,
            "episode": w.meta.name if w else "",
            "path": str(w.path) if w else self.last_path,
            "episodes_saved": self.episodes_saved,
            "episodes_discarded": self.episodes_discarded,
            "messages": self._closed_messages + (w.total_messages if w else 0),
            "drops": self._closed_drops + (w.total_drops if w else 0),
            "last_error": (w.error if w and w.error else self.last_error),
        }

    # --- inputs ----------------------------------------------------------------------------
    def on_message(self, topic: str, data: bytes, stamp_ns: int | None = None) -> None:
        w = self.writer
        if w is not None:
            w.put(topic, self.clock_ns() if stamp_ns is None else stamp_ns, data)

    def on_task_status(self, status: dict[str, Any]) -> None:
        with self._lock:
            self.task_status = dict(status)
            if self.writer is not None:
                self._success_seen |= bool(status.get("success"))
                self._pickup_seen |= bool(status.get("pickup"))

    def on_controller(self, side: str, buttons: dict[str, bool]) -> None:
        """Edge-triggered: an action fires when its button goes from released to pressed."""
        for b in self.bindings:
            if b.side != side or b.button not in buttons:
                continue
            now = bool(buttons[b.button])
            was = self._pressed.get((b.side, b.button), False)
            self._pressed[(b.side, b.button)] = now
            if now and not was:
                self.do(b.action, {"source": f"{side}.{b.button}"})

    def on_command(self, text: str) -> None:
        cmd, extra = parse_command(text)
        self.do(cmd, extra)

    def do(self, action: str, extra: dict[str, Any] | None = None) -> None:
        extra = dict(extra or {})
        extra.pop("source", None)
        if action == "start_stop":
            action = "stop" if self.recording else "start"
        if action == "start":
            self.start(extra)
        elif action == "stop":
            self.stop(extra)
        elif action == "discard":
            self.discard()
        else:
            raise ValueError(f"unknown recorder action {action!r}")

    # --- episode control -------------------------------------------------------------------
    def _episode_name(self, task: str, seed: int | None = None) -> str:
        self._counter += 1
        # Wall time for names (the node clock may be simulated time starting at zero); the seed
        # too when there is one, so parallel recorders sharing a folder never pick one name.
        stamp = time.strftime("%Y%m%d_%H%M%S", time.localtime())
        seeded = "" if seed is None else f"_seed{seed:05d}"
        base = f"{task or 'episode'}{seeded}_{stamp}"
        name = base
        k = 1
        while (self.output_dir / name).exists():
            k += 1
            name = f"{base}_{k}"
        return name

    def start(self, extra: dict[str, Any] | None = None) -> bool:
        """Begin an episode; a start while recording is ignored (logged)."""
        with self._lock:
            if self.writer is not None:
                log.warning("start ignored: already recording %s", self.writer.meta.name)
                return False
            st = self.task_status
            task = str((extra or {}).get("task") or st.get("task", ""))
            seed = int(st["seed"]) if "seed" in st and st.get("task") else None
            if (extra or {}).get("seed") is not None:
                seed = int(extra["seed"])
            meta = EpisodeMetadata(
                name=self._episode_name(task, seed),
                task=task,
                seed=seed,
                init=str(st.get("init", "")),
                operator=str((extra or {}).get("operator") or self.operator),
                start_time_ns=self.clock_ns(),
            )
            if extra:
                meta.update({k: v for k, v in extra.items() if k not in ("task", "operator")})
            if "episode" in st:
                meta.extra["sim_episode"] = st["episode"]
            self._success_seen = False
            self._pickup_seen = False
            try:
                self.output_dir.mkdir(parents=True, exist_ok=True)
                writer = EpisodeWriter(self.output_dir / meta.name, self.topics, meta,
                                       typestore=self.typestore, **self.writer_options)
                writer.open()
            except (OSError, ValueError) as e:
                self.last_error = f"could not start episode: {e}"
                log.error(self.last_error)
                self.on_change()
                return False
            self.writer = writer
            self.last_error = ""
            log.info("recording episode %s", meta.name)
        self.on_change()
        return True

    def stop(self, extra: dict[str, Any] | None = None, wait: bool | None = None
             ) -> EpisodeMetadata | None:
        """End and save the episode; ``extra`` may carry ``success`` (the operator's mark).

        With ``background_close`` (the node) the bag is finished on a thread of its own, so a
        long drain (a backlog of frames to compress) never stalls the graph; the status says
        idle at once and counts the episode as saved when its file is complete.
        """
        with self._lock:
            w, self.writer = self.writer, None
            if w is None:
                log.warning("stop ignored: not recording")
                return None
            updates = dict(extra or {})
            if "success" in updates:
                updates["success_marked"] = bool(updates.pop("success"))
            st = self.task_status
            if st.get("task") and not w.meta.task:
                # The simulation's first status came only after the start.
                updates.setdefault("task", str(st["task"]))
                updates.setdefault("seed", int(st.get("seed", 0)))
                updates.setdefault("init", str(st.get("init", "")))
            if st.get("task"):
                updates.setdefault("success_detected", self._success_seen)
                updates.setdefault("pickup_detected", self._pickup_seen)
            updates["end_time_ns"] = self.clock_ns()
            self.last_path = str(w.path)
        background = self.background_close if wait is None else not wait
        if background:
            t = threading.Thread(target=self._finish, args=(w, updates), daemon=False,
                                 name=f"close-{w.meta.name}")
            self._closing.append(t)
            t.start()
            self.on_change()
            return None
        return self._finish(w, updates)

    def _finish(self, w: EpisodeWriter, updates: dict[str, Any]) -> EpisodeMetadata:
        meta = w.close(updates)
        with self._lock:
            self.episodes_saved += 1
            self._closed_messages += w.total_messages
            self._closed_drops += w.total_drops
            self.last_error = meta.error
        if meta.total_drops:
            log.warning("episode %s: %d messages dropped (%s)", meta.name, meta.total_drops,
                        {k: v for k, v in meta.drops.items() if v})
        log.info("saved episode %s (%d messages, complete=%s)", meta.name,
                 w.total_messages, meta.complete)
        self.on_change()
        return meta

    def wait_closed(self) -> None:
        """Block until every episode being finished in the background is on disk."""
        while self._closing:
            self._closing.pop().join()

    def discard(self) -> bool:
        with self._lock:
            w, self.writer = self.writer, None
            if w is None:
                log.warning("discard ignored: not recording")
                return False
            w.discard()
            self.episodes_discarded += 1
            log.info("discarded episode %s", w.meta.name)
        self.on_change()
        return True

    def close(self) -> None:
        """Shutdown: an open episode is saved (ended by shutdown), not lost."""
        if self.writer is not None:
            self.stop({"ended_by": "shutdown"}, wait=True)
        self.wait_closed()
