"""A recorded episode into rerun: every viewed topic on the bag's own time line, camera frames
decimated to a rate, so the web viewer's time slider scrubs through the demonstration."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import rerun as rr

from hato.data import bags
from hato.graph import msgs as gmsgs
from hato.viewer.core import RateLimiter
from hato.viewer.rerun_log import IMAGE_KINDS, STREAMS, RigLogger

log = logging.getLogger(__name__)


@dataclass
class BagLogResult:
    logged: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, int] = field(default_factory=dict)  # decimated away
    bad: dict[str, str] = field(default_factory=dict)  # topic -> first error
    start_ns: int = 0
    end_ns: int = 0


def log_bag(path: Path | str, logger: RigLogger, image_rate_hz: float = 5.0,
            progress: bool = False) -> BagLogResult:
    """Log the viewed topics of one bag; a message that does not decode is counted, not fatal."""
    limiter = RateLimiter(image_rate_hz)
    ts = gmsgs.typestore()
    out = BagLogResult()
    reader = bags.open_reader(path)
    try:
        conns = [c for c in reader.connections if c.topic in STREAMS]
        total = sum(c.msgcount for c in conns)
        out.start_ns, out.end_ns = reader.start_time, reader.end_time
        logger.log_static()
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=total, unit="msg", desc=Path(path).name, leave=False)
        for conn, stamp, raw in reader.messages(connections=conns):
            if bar is not None:
                bar.update()
            topic = conn.topic
            if STREAMS[topic][0] in IMAGE_KINDS and not limiter.ready(topic, stamp * 1e-9):
                out.skipped[topic] = out.skipped.get(topic, 0) + 1
                continue
            try:
                logger.log(topic, gmsgs.decode_cdr(raw, conn.msgtype, ts), stamp)
            except Exception as e:  # noqa: BLE001 - a damaged message is reported, not fatal
                out.bad.setdefault(topic, f"{type(e).__name__}: {e}")
                continue
            out.logged[topic] = out.logged.get(topic, 0) + 1
        if bar is not None:
            bar.close()
    finally:
        reader.close()
    for topic, err in out.bad.items():
        log.warning("%s: messages on %s not drawn (%s)", path, topic, err)
    return out


def bag_recording(path: Path | str) -> rr.RecordingStream:
    return rr.RecordingStream("hato", recording_id=f"bag-{Path(path).resolve().name}")
