"""Reading, inspecting, checking and repairing episode bags.

An episode is a rosbag2 directory (metadata.yaml + one .mcap or .db3 file) with the recorder's
``episode.json`` beside it. A recorder killed mid-episode leaves a storage file without an index or
metadata.yaml; :func:`repair_bag` salvages the readable prefix into a proper bag.
"""

from __future__ import annotations

import json
import logging
import shutil
import sqlite3
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from hato.graph.msgs import decode_cdr
from hato.recording.episode import (
    CUSTOM_DATA_KEY,
    EpisodeMetadata,
    read_metadata,
    write_metadata,
)

log = logging.getLogger(__name__)

STORAGE_SUFFIXES = (".mcap", ".db3")


class BagError(RuntimeError):
    """A bag that cannot be used; the message names the bag and the problem."""


def is_bag_dir(path: Path) -> bool:
    path = Path(path)
    return path.is_dir() and (
        (path / "metadata.yaml").is_file()
        or any(path.glob("*.mcap"))
        or any(path.glob("*.db3"))
    )


def find_bags(paths: Iterable[Path | str]) -> list[Path]:
    """Bag directories named directly, or found one level below a directory of episodes."""
    out: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such bag or directory")
        if is_bag_dir(p):
            out.append(p)
        elif p.is_dir():
            out.extend(sorted(c for c in p.iterdir()
                              if not c.name.startswith(".") and is_bag_dir(c)))
        else:
            raise BagError(f"{p}: not a rosbag2 directory")
    return out


def open_reader(path: Path | str) -> Reader:
    """An opened rosbags Reader, with a clear error naming the bag when it cannot be read."""
    path = Path(path)
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"{path}: no metadata.yaml (recorder crashed? try `hato bag repair {path}`)")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as e:  # noqa: BLE001 - rosbags raises several error types
        raise BagError(f"{path}: cannot open bag ({e}); try `hato bag repair {path}`") from e
    return reader


def bag_yaml(path: Path | str) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of metadata.yaml ({} when absent)."""
    import yaml

    file = Path(path) / "metadata.yaml"
    if not file.is_file():
        return {}
    data = yaml.safe_load(file.read_text()) or {}
    return data.get("rosbag2_bagfile_information", {}) or {}


def episode_metadata(path: Path | str, reader: Reader | None = None) -> EpisodeMetadata | None:
    """The sidecar if present, else the copy stored in metadata.yaml custom_data."""
    meta = read_metadata(path)
    if meta is not None:
        return meta
    custom = bag_yaml(path).get("custom_data") or {}
    if CUSTOM_DATA_KEY in custom:
        return EpisodeMetadata.from_dict(json.loads(custom[CUSTOM_DATA_KEY]))
    return None


def iter_messages(reader: Reader, topics: Iterable[str] | None = None
                  ) -> Iterator[tuple[Connection, int, bytes]]:
    conns = reader.connections if topics is None else [
        c for c in reader.connections if c.topic in set(topics)]
    yield from reader.messages(connections=conns)


# --- info ------------------------------------------------------------------------------------
@dataclass
class TopicStats:
    topic: str
    msgtype: str
    count: int
    rate_hz: float
    first_ns: int | None
    last_ns: int | None


@dataclass
class BagInfo:
    path: Path
    storage: str
    duration_s: float
    start_ns: int
    message_count: int
    size_bytes: int
    topics: list[TopicStats] = field(default_factory=list)
    metadata: EpisodeMetadata | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": str(self.path),
            "storage": self.storage,
            "duration_s": self.duration_s,
            "start_ns": self.start_ns,
            "message_count": self.message_count,
            "size_bytes": self.size_bytes,
            "topics": [t.__dict__ for t in self.topics],
            "metadata": self.metadata.to_dict() if self.metadata else None,
        }


def dir_size(path: Path) -> int:
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file())


def bag_info(path: Path | str, scan: bool = True) -> BagInfo:
    """Topics, counts, rates and duration (from a scan of timestamps when ``scan``)."""
    path = Path(path)
    reader = open_reader(path)
    try:
        stats: dict[int, list[int]] = {c.id: [] for c in reader.connections}
        if scan:
            for conn, stamp, _ in reader.messages():
                stats[conn.id].append(stamp)
        topics = []
        for c in reader.connections:
            stamps = stats[c.id]
            count = len(stamps) if scan else c.msgcount
            first = min(stamps) if stamps else None
            last = max(stamps) if stamps else None
            rate = (count - 1) / ((last - first) * 1e-9) if stamps and last > first else 0.0
            topics.append(TopicStats(c.topic, c.msgtype, count, rate, first, last))
        info = BagInfo(
            path=path,
            storage=str(bag_yaml(path).get("storage_identifier", "")),
            duration_s=reader.duration * 1e-9 if reader.message_count else 0.0,
            start_ns=reader.start_time if reader.message_count else 0,
            message_count=reader.message_count,
            size_bytes=dir_size(path),
            topics=topics,
            metadata=episode_metadata(path, reader),
        )
    finally:
        reader.close()
    return info


def format_info(info: BagInfo) -> str:
    lines = [
        f"bag:       {info.path}",
        f"storage:   {info.storage}   size: {info.size_bytes / 2**20:.1f} MiB",
        f"duration:  {info.duration_s:.3f} s   messages: {info.message_count}",
    ]
    m = info.metadata
    if m is not None:
        lines.append(f"episode:   {m.name}  task={m.task or '-'} seed={m.seed} init={m.init or '-'} "
                     f"operator={m.operator or '-'}")
        lines.append(f"success:   detected={m.success_detected} marked={m.success_marked}  "
                     f"complete={m.complete}{'  repaired' if m.repaired else ''}")
        if m.error:
            lines.append(f"error:     {m.error}")
        lines.append(f"drops:     {m.total_drops}" + (
            "  (" + ", ".join(f"{k}: {v}" for k, v in sorted(m.drops.items()) if v) + ")"
            if m.total_drops else ""))
    else:
        lines.append("episode:   (no hato episode metadata)")
    width = max((len(t.topic) for t in info.topics), default=10)
    lines.append("topics:")
    for t in sorted(info.topics, key=lambda t: t.topic):
        lines.append(f"  {t.topic:<{width}}  {t.count:>7}  {t.rate_hz:8.2f} Hz  {t.msgtype}")
    return "\n".join(lines)


# --- check -----------------------------------------------------------------------------------
@dataclass
class CheckReport:
    """What :func:`check_bag_report` found: problems (empty = ok) and what was decoded."""

    problems: list[str]
    decoded: dict[str, int] = field(default_factory=dict)  # topic -> messages decoded
    undecodable: dict[str, int] = field(default_factory=dict)  # topic -> of those, failed
    messages: int = 0  # messages read
    sample: int | None = None  # None: every message was decoded


def check_bag(path: Path | str, typestore: Any = None, require_complete: bool = True,
              sample: int | None = None) -> list[str]:
    """Problems of one episode (empty when it is readable, complete and consistent); see
    :func:`check_bag_report`."""
    return check_bag_report(path, typestore, require_complete, sample).problems


def _sampled(index: int, count: int, sample: int | None) -> bool:
    """Whether message ``index`` of ``count`` on a topic is decoded: all of them, or every
    ``ceil(count / sample)``-th from the first, and the last (about ``sample`` in all)."""
    if sample is None or count <= sample:
        return True
    return index % -(-count // sample) == 0 or index == count - 1


def check_bag_report(path: Path | str, typestore: Any = None, require_complete: bool = True,
                     sample: int | None = None) -> CheckReport:
    """Check one episode: every message is read and deserialized (``sample``: only that many per
    topic, spread over the episode), per-topic counts match metadata.yaml and the episode
    metadata, timestamps lie inside the recorded interval. Messages that do not deserialize are
    counted per topic (other MCAP readers would fail on them too)."""
    from hato.data.typestore import get_typestore

    ts = typestore or get_typestore()
    path = Path(path)
    report = CheckReport([], sample=sample)
    problems = report.problems
    try:
        reader = open_reader(path)
    except BagError as e:
        side = read_metadata(path)
        if side is not None and side.error:
            report.problems += [str(e), f"episode marked incomplete: {side.error}"]
        else:
            report.problems.append(str(e))
        return report
    try:
        meta = episode_metadata(path, reader)
        counts: dict[str, int] = {}
        expected = {c.id: c.msgcount for c in reader.connections}
        first_error: dict[str, str] = {}
        start, end = reader.start_time, reader.end_time
        outside = 0
        try:
            for conn, stamp, raw in reader.messages():
                k = counts.get(conn.topic, 0)
                counts[conn.topic] = k + 1
                report.messages += 1
                if stamp < start or stamp > end:
                    outside += 1
                if not _sampled(k, expected.get(conn.id, 0), sample):
                    continue
                report.decoded[conn.topic] = report.decoded.get(conn.topic, 0) + 1
                try:
                    decode_cdr(raw, conn.msgtype, ts)
                except Exception as e:  # noqa: BLE001 - whatever the decoder raises, count it
                    report.undecodable[conn.topic] = report.undecodable.get(conn.topic, 0) + 1
                    first_error.setdefault(conn.topic, f"message {k} at {stamp} ns: "
                                                       f"{type(e).__name__}: {e}")
        except Exception as e:  # noqa: BLE001 - a read failure makes the rest unreadable
            problems.append(f"unreadable message data: {e}")
        for topic in sorted(report.undecodable):
            problems.append(f"{topic}: {report.undecodable[topic]} of "
                            f"{report.decoded[topic]} decoded messages do not deserialize "
                            f"(first: {first_error[topic]})")
        if outside:
            problems.append(f"{outside} messages outside the bag's time range")
        for c in reader.connections:
            if counts.get(c.topic, 0) != c.msgcount:
                problems.append(f"{c.topic}: metadata.yaml says {c.msgcount} messages, "
                                f"found {counts.get(c.topic, 0)}")
        if meta is None:
            problems.append("no episode metadata (episode.json)")
        else:
            if require_complete and not meta.complete:
                problems.append("episode marked incomplete" + (f": {meta.error}" if meta.error
                                                                else ""))
            for topic, n in meta.messages.items():
                stored = counts.get(topic, 0) + counts.get(f"{topic}/compressed", 0)
                if stored != n:
                    problems.append(f"{topic}: episode metadata says {n} messages, found {stored}")
        if reader.message_count == 0:
            problems.append("bag has no messages")
    finally:
        reader.close()
    return report


# --- repair ----------------------------------------------------------------------------------
@dataclass
class Salvaged:
    connections: list[dict[str, Any]]  # topic, msgtype, msgdef, qos (serialized), digest
    messages: list[tuple[int, int, bytes]]  # connection index, timestamp, data


def _salvage_mcap(file: Path) -> Salvaged:
    from mcap.exceptions import McapError
    from mcap.records import Channel, DataEnd, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, Schema] = {}
    chans: dict[int, int] = {}
    conns: list[dict[str, Any]] = []
    msgs: list[tuple[int, int, bytes]] = []
    with open(file, "rb") as f:
        reader = StreamReader(f, emit_chunks=False)
        try:
            for rec in reader.records:
                if isinstance(rec, DataEnd):
                    break  # the summary after it only repeats schemas and channels
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel) and rec.id not in chans:
                    sch = schemas.get(rec.schema_id)
                    meta = rec.metadata or {}
                    qos = meta.get("offered_qos_profiles", "")
                    chans[rec.id] = len(conns)
                    conns.append({
                        "topic": rec.topic,
                        "msgtype": sch.name if sch else "",
                        "msgdef": sch.data.decode() if sch else "",
                        "qos": qos,
                    })
                elif isinstance(rec, Message) and rec.channel_id in chans:
                    msgs.append((chans[rec.channel_id], rec.log_time, bytes(rec.data)))
        except (McapError, EOFError, ValueError, OSError, Exception) as e:  # noqa: BLE001
            # A truncated tail ends the readable prefix; everything before it is kept.
            log.info("%s: readable prefix ends (%s)", file, type(e).__name__)
    return Salvaged(conns, msgs)


def _salvage_sqlite(file: Path) -> Salvaged:
    # Read-write on purpose: opening rolls back a transaction the crash left in the journal,
    # which leaves exactly the committed (flushed) prefix.
    con = sqlite3.connect(f"file:{file}", uri=True)
    try:
        rows = con.execute(
            "SELECT id, name, type, offered_qos_profiles FROM topics ORDER BY id").fetchall()
        defs = {r[0]: r[1] for r in con.execute(
            "SELECT topic_type, encoded_message_definition FROM message_definitions")}
        index = {}
        conns = []
        for tid, name, mtype, qos in rows:
            index[tid] = len(conns)
            conns.append({"topic": name, "msgtype": mtype, "msgdef": defs.get(mtype, ""),
                          "qos": qos})
        msgs = [(index[t], int(s), bytes(d)) for t, s, d in con.execute(
            "SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp") if t in index]
    finally:
        con.close()
    return Salvaged(conns, msgs)


def _qos_from_text(text: str) -> list[Any]:
    if not text:
        return []
    from rosbags.rosbag2.metadata import parse_qos

    try:
        import yaml

        data = yaml.safe_load(text)
        return parse_qos(data) if isinstance(data, list) else []
    except Exception:  # noqa: BLE001 - QoS is advisory; a bag without it still plays
        return []


def repair_bag(path: Path | str, typestore: Any = None, keep_damaged: bool = False
               ) -> dict[str, Any]:
    """Rebuild a bag (index, summary, metadata.yaml) from the readable prefix of its storage.

    The episode metadata is kept, marked ``repaired`` and incomplete, and its message counts are
    replaced by what was recovered. Returns a summary of what was salvaged.
    """
    from hato.data.typestore import get_typestore

    ts = typestore or get_typestore()
    path = Path(path)
    files = sorted(f for f in path.iterdir() if f.suffix in STORAGE_SUFFIXES)
    if not files:
        raise BagError(f"{path}: no .mcap or .db3 storage file to repair")
    if len(files) > 1:
        raise BagError(f"{path}: several storage files ({[f.name for f in files]}); "
                       "only single-file episodes are repaired")
    file = files[0]
    storage = "mcap" if file.suffix == ".mcap" else "sqlite3"
    salvaged = _salvage_mcap(file) if storage == "mcap" else _salvage_sqlite(file)
    if not salvaged.connections:
        raise BagError(f"{path}: nothing readable in {file.name}")

    meta = read_metadata(path) or EpisodeMetadata(name=path.name)
    tmp = path.parent / f".{path.name}.repair"
    shutil.rmtree(tmp, ignore_errors=True)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer(tmp, version=9, storage_plugin=plugin)
    writer.open()
    conns = []
    counts: dict[str, int] = {}
    try:
        for c in salvaged.connections:
            try:
                msgdef, _ = ts.generate_msgdef(c["msgtype"], ros_version=2)
                digest = ts.hash_rihs01(c["msgtype"])
            except Exception:  # noqa: BLE001 - a type unknown here keeps its stored definition
                msgdef, digest = c["msgdef"], "RIHS01_" + "0" * 64
            conns.append(writer.add_connection(c["topic"], c["msgtype"], msgdef=msgdef,
                                               rihs01=digest,
                                               offered_qos_profiles=_qos_from_text(c["qos"])))
            counts[c["topic"]] = 0
        for idx, stamp, data in sorted(salvaged.messages, key=lambda m: m[1]):
            writer.write(conns[idx], stamp, data)
            counts[salvaged.connections[idx]["topic"]] += 1
        meta.repaired = True
        meta.complete = False
        recorded = {k.removesuffix("/compressed"): v for k, v in counts.items()}
        meta.messages = {k: recorded.get(k, 0) for k in (meta.messages or recorded)}
        if salvaged.messages and meta.end_time_ns is None:
            meta.end_time_ns = max(m[1] for m in salvaged.messages)
        if not meta.error:
            meta.error = "recording ended without closing the bag (repaired)"
        custom = meta.to_dict()
        writer.set_custom_data(CUSTOM_DATA_KEY, json.dumps(custom))
        writer.close()
    except BaseException:
        writer.abort()
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    # Swap in the rebuilt storage under the original name scheme.
    new_file = next(f for f in tmp.iterdir() if f.suffix in STORAGE_SUFFIXES)
    if keep_damaged:
        file.rename(file.with_name(file.name + ".damaged"))
    else:
        file.unlink()
    for suffix in ("-journal", "-wal", "-shm"):  # never let an old journal meet the new file
        file.with_name(file.name + suffix).unlink(missing_ok=True)
    target = path / f"{path.name}{file.suffix}"
    new_file.rename(target)
    meta_text = (tmp / "metadata.yaml").read_text()
    meta_text = meta_text.replace(new_file.name, target.name)
    (path / "metadata.yaml").write_text(meta_text)
    write_metadata(path, meta)
    shutil.rmtree(tmp, ignore_errors=True)
    times = [m[1] for m in salvaged.messages]
    return {
        "path": str(path),
        "storage": storage,
        "messages": len(salvaged.messages),
        "topics": counts,
        "first_ns": min(times) if times else None,
        "last_ns": max(times) if times else None,
    }


# --- decoding helpers shared by the dataset builder, view and replay --------------------------
def decode_image(msg: Any, msgtype: str) -> np.ndarray:
    """HxW (depth, mono) or HxWx3 RGB array from a sensor_msgs Image or CompressedImage."""
    if msgtype.endswith("CompressedImage"):
        import cv2

        buf = np.asarray(msg.data, dtype=np.uint8)
        img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
        if img is None:
            raise ValueError(f"cannot decode compressed image (format {msg.format!r})")
        if img.ndim == 3:
            img = img[:, :, ::-1]  # OpenCV decodes to BGR; callers get RGB
        return np.ascontiguousarray(img)
    h, w, enc = int(msg.height), int(msg.width), msg.encoding
    data = np.asarray(msg.data, dtype=np.uint8)
    if enc in ("16UC1", "mono16"):
        img = np.frombuffer(data.tobytes(), dtype=">u2" if msg.is_bigendian else "<u2")
        step = int(msg.step) // 2 or w
        return img[: h * step].reshape(h, step)[:, :w].astype(np.uint16)
    if enc in ("rgb8", "bgr8"):
        step = int(msg.step) or 3 * w
        img = data[: h * step].reshape(h, step)[:, : 3 * w].reshape(h, w, 3)
        return np.ascontiguousarray(img[:, :, ::-1] if enc == "bgr8" else img)
    if enc == "mono8":
        step = int(msg.step) or w
        return data[: h * step].reshape(h, step)[:, :w].copy()
    raise ValueError(f"unsupported image encoding {enc!r}")
