"""One rosbag2 per episode, written off the caller's thread through a bounded queue.

Why this shape: subscription callbacks must never block on disk, so :meth:`EpisodeWriter.put`
only appends the CDR bytes to a queue bounded in messages and bytes; a writer thread drains it into
a ``rosbags`` Writer (metadata version 9, MCAP or sqlite3). When the queue is full the message is
dropped and counted per topic, and the counts end up in the episode metadata. The open chunk is
flushed every ``flush_interval_s`` so that a SIGKILL loses at most that much (``hato bag repair``
rebuilds the index of such a bag). Optional image compression runs on a small thread pool
(OpenCV releases the GIL) while the write order stays the arrival order.
"""

from __future__ import annotations

import collections
import concurrent.futures
import errno
import json
import logging
import os
import shutil
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer

from hato.graph.msgs import decode_cdr
from hato.recording.episode import CUSTOM_DATA_KEY, EpisodeMetadata, write_metadata

log = logging.getLogger(__name__)

IMAGE_TYPE = "sensor_msgs/msg/Image"
COMPRESSED_TYPE = "sensor_msgs/msg/CompressedImage"
COMPRESSIONS = ("none", "jpeg", "png")
STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
SMALL_MESSAGE = 64 * 1024
SMALL_RESERVE = 16 * 2**20


@dataclass(frozen=True)
class RecordedTopic:
    """A topic to record: its name, ROS type ("pkg/msg/Type") and QoS profile name."""

    name: str
    msgtype: str
    qos: str = "state"


def qos_for(profile: str) -> Qos:
    """The rosbags QoS record of a topic-table profile, so ``ros2 bag play`` offers the same."""
    zero = QosTime(0, 0)
    table = {
        "state": (QosReliability.RELIABLE, QosDurability.VOLATILE, 10),
        "sensor": (QosReliability.RELIABLE, QosDurability.VOLATILE, 5),
        "latched": (QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, 1),
        "clock": (QosReliability.BEST_EFFORT, QosDurability.VOLATILE, 1),
    }
    if profile not in table:
        raise ValueError(f"unknown QoS profile {profile!r}; expected one of {sorted(table)}")
    rel, dur, depth = table[profile]
    return Qos(QosHistory.KEEP_LAST, depth, rel, dur, zero, zero, QosLiveliness.AUTOMATIC, zero,
               False)


class ImageEncoder:
    """Turns a serialized sensor_msgs/Image into a serialized sensor_msgs/CompressedImage.

    Colour goes to JPEG (quality ``jpeg_quality``) or PNG; depth (16-bit) always to lossless PNG.
    The ``format`` strings follow image_transport's "compressed" plugin convention.
    """

    def __init__(self, typestore: Any, colour: str = "jpeg", jpeg_quality: int = 90,
                 png_level: int = 1) -> None:
        if colour not in ("jpeg", "png"):
            raise ValueError(f"colour compression must be 'jpeg' or 'png', got {colour!r}")
        if not 1 <= int(jpeg_quality) <= 100:
            raise ValueError(f"jpeg_quality must be in 1..100, got {jpeg_quality}")
        self.ts = typestore
        self.colour = colour
        self.jpeg_quality = int(jpeg_quality)
        self.png_level = int(png_level)
        self._compressed = typestore.types[COMPRESSED_TYPE]
        import cv2

        # zlib level 1 with the "sub" row filter: about half the time of OpenCV's default
        # adaptive filtering for 16-bit depth, at the same size (measured on 640x480 frames).
        self._png_params = [cv2.IMWRITE_PNG_COMPRESSION, self.png_level,
                            cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB]

    def encode(self, cdr: bytes) -> bytes:
        import cv2

        msg = decode_cdr(cdr, IMAGE_TYPE, self.ts)
        enc = msg.encoding
        h, w = int(msg.height), int(msg.width)
        data = np.asarray(msg.data, dtype=np.uint8)
        if enc in ("16UC1", "mono16"):
            img = np.frombuffer(data, dtype=">u2" if msg.is_bigendian else "<u2")
            img = img[: h * w].reshape(h, w).astype(np.uint16, copy=False)
            ok, buf = cv2.imencode(".png", img, self._png_params)
            fmt = f"{enc}; png compressed mono16"
        elif enc in ("rgb8", "bgr8", "mono8"):
            channels = 1 if enc == "mono8" else 3
            step = int(msg.step) or w * channels
            img = data[: h * step].reshape(h, step)[:, : w * channels].reshape(h, w, channels)
            if enc == "rgb8":
                img = img[:, :, ::-1]  # OpenCV encodes BGR
            img = np.ascontiguousarray(img)
            target = "mono8" if enc == "mono8" else "bgr8"
            if self.colour == "jpeg":
                params = [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality]
                ok, buf = cv2.imencode(".jpg", img, params)
            else:
                ok, buf = cv2.imencode(".png", img, self._png_params)
            fmt = f"{enc}; {self.colour} compressed {target}"
        else:
            raise ValueError(f"cannot compress image encoding {enc!r}")
        if not ok:
            raise ValueError(f"OpenCV failed to encode a {enc} {w}x{h} image")
        out = self._compressed(header=msg.header, format=fmt, data=buf.reshape(-1))
        return bytes(self.ts.serialize_cdr(out, COMPRESSED_TYPE))


@dataclass
class _Item:
    topic: str
    timestamp: int
    data: bytes


class EpisodeWriter:
    """Writes one episode bag; thread-safe :meth:`put`, then :meth:`close` or :meth:`discard`."""

    def __init__(
        self,
        path: Path | str,
        topics: Sequence[RecordedTopic],
        metadata: EpisodeMetadata,
        *,
        typestore: Any = None,
        storage: str = "mcap",
        compress_images: str = "none",
        jpeg_quality: int = 90,
        queue_size: int = 20000,
        queue_mb: float = 1024.0,
        flush_interval_s: float = 1.0,
        compress_workers: int = 2,
        writer_nice: int = 10,
    ) -> None:
        if storage not in STORAGES:
            raise ValueError(f"storage must be one of {sorted(STORAGES)}, got {storage!r}")
        if compress_images not in COMPRESSIONS:
            raise ValueError(f"compress_images must be one of {COMPRESSIONS}, got "
                             f"{compress_images!r}")
        if queue_size < 1 or queue_mb <= 0:
            raise ValueError("queue_size and queue_mb must be positive")
        if flush_interval_s <= 0:
            raise ValueError("flush_interval_s must be positive")
        if not topics:
            raise ValueError("an episode needs at least one topic to record")
        if typestore is None:
            from hato.data.typestore import get_typestore

            typestore = get_typestore()
        self.path = Path(path)
        self.ts = typestore
        self.topics = {t.name: t for t in topics}
        self.meta = metadata
        self.meta.storage = storage
        self.meta.compress_images = compress_images
        self.storage = storage
        self.compress = compress_images
        self.queue_size = int(queue_size)
        self.queue_bytes = int(queue_mb * 2**20)
        self.flush_interval_s = float(flush_interval_s)
        self._encoder = (ImageEncoder(typestore, compress_images, jpeg_quality)
                         if compress_images != "none" else None)
        self._workers = max(1, int(compress_workers))
        self.writer_nice = int(writer_nice)
        self._pool: concurrent.futures.ThreadPoolExecutor | None = None
        self._queue: collections.deque[_Item] = collections.deque()
        self._queued_bytes = 0
        self._cv = threading.Condition()
        self._stop = False
        self._abort = False
        self._thread: threading.Thread | None = None
        self._writer: Writer | None = None
        self._conns: dict[str, Any] = {}
        self._compressed_topics: set[str] = set()
        self.counts: dict[str, int] = {name: 0 for name in self.topics}
        self.drops: dict[str, int] = {name: 0 for name in self.topics}
        self.bytes_written = 0
        self.error = ""
        self._closed = False

    # --- lifecycle -----------------------------------------------------------------------
    def open(self) -> EpisodeWriter:
        """Start the writer thread, which creates the bag and its connections (sqlite3 objects
        must stay on the thread that made them); errors of that step are raised here."""
        if self.path.exists():
            raise FileExistsError(f"{self.path} exists already; episodes are never overwritten")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._ready = threading.Event()
        self._open_error: BaseException | None = None
        self._final = "abort"
        if self._encoder is not None:
            self._pool = concurrent.futures.ThreadPoolExecutor(
                self._workers, thread_name_prefix="bag-encode", initializer=self._lower_priority)
        self._thread = threading.Thread(target=self._thread_main, name=f"bag-{self.path.name}",
                                        daemon=True)
        self._thread.start()
        self._ready.wait()
        if self._open_error is not None:
            self._thread.join()
            self._thread = None
            if self._pool is not None:
                self._pool.shutdown(wait=False)
                self._pool = None
            raise self._open_error
        return self

    def _open_bag(self) -> None:
        writer = Writer(self.path, version=9, storage_plugin=STORAGES[self.storage])
        try:
            writer.open()
            for t in self.topics.values():
                self._conns[t.name] = self._add_connection(writer, t)
            self.meta.messages = dict(self.counts)
            self.meta.drops = dict(self.drops)
            self.meta.complete = False
            write_metadata(self.path, self.meta)
        except BaseException:
            try:
                writer.abort()
            finally:
                shutil.rmtree(self.path, ignore_errors=True)
            raise
        self._writer = writer

    def _lower_priority(self) -> None:
        """Writing and encoding yield the CPU to message reception (Linux per-thread nice): the
        queue absorbs a backlog, a starved receiver loses messages for good."""
        if self.writer_nice > 0 and hasattr(os, "setpriority"):
            try:
                os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), self.writer_nice)
            except OSError:
                pass

    def _thread_main(self) -> None:
        self._lower_priority()
        try:
            self._open_bag()
        except BaseException as e:  # noqa: BLE001 - handed to open()
            self._open_error = e
            self._ready.set()
            return
        self._ready.set()
        try:
            self._run()
        except Exception as e:  # noqa: BLE001 - never die silently: the episode is marked
            log.exception("bag writer failed")
            self.error = self.error or f"bag writer failed on {self.path}: {e}"
        finally:
            self._finalize()

    def _finalize(self) -> None:
        """On the writer thread: close (index, metadata.yaml) or abort the storage."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        try:
            if self._final == "close":
                # Also after a write error (disk full): closing keeps what was written readable;
                # if even that fails the storage is aborted and `hato bag repair` salvages it.
                self._sync_meta()
                writer.set_custom_data(CUSTOM_DATA_KEY, json.dumps(self._meta_for_custom_data()))
                writer.close()
                return
        except OSError as e:
            self._record_error(e)
        except Exception as e:  # noqa: BLE001 - reported as an incomplete episode
            self.error = self.error or f"closing {self.path} failed: {e}"
        try:
            writer.abort()
        except Exception:  # noqa: BLE001 - the bag is already reported broken
            pass

    def _add_connection(self, writer: Writer, t: RecordedTopic) -> Any:
        msgtype, name = t.msgtype, t.name
        if self._encoder is not None and msgtype == IMAGE_TYPE:
            msgtype, name = COMPRESSED_TYPE, f"{t.name}/compressed"
            self._compressed_topics.add(t.name)
        try:
            self.ts.get_msgdef(msgtype)
        except Exception as e:  # noqa: BLE001 - rosbags raises its own TypesysError
            raise ValueError(f"topic {t.name!r}: message type {msgtype!r} is not known") from e
        return writer.add_connection(name, msgtype, typestore=self.ts,
                                     offered_qos_profiles=[qos_for(t.qos)])

    def put(self, topic: str, timestamp_ns: int, data: bytes) -> bool:
        """Queue one serialized message; never blocks. False (and a counted drop) when full."""
        if topic not in self.topics:
            raise KeyError(f"topic {topic!r} is not recorded in this episode")
        n = len(data)
        with self._cv:
            if self._stop or self.error:
                self.drops[topic] += 1
                return False
            # Small (state) messages have a reserve beyond the byte bound, so a backlog of
            # camera frames drops frames first, not joint states or commands.
            limit = self.queue_bytes + (SMALL_RESERVE if n <= SMALL_MESSAGE else 0)
            if len(self._queue) >= self.queue_size or (
                self._queued_bytes + n > limit and self._queue
            ):
                self.drops[topic] += 1
                return False
            self._queue.append(_Item(topic, int(timestamp_ns), data))
            self._queued_bytes += n
            self._cv.notify()
        return True

    @property
    def queued(self) -> int:
        return len(self._queue)

    @property
    def total_drops(self) -> int:
        return int(sum(self.drops.values()))

    @property
    def total_messages(self) -> int:
        return int(sum(self.counts.values()))

    def close(self, updates: dict[str, Any] | None = None) -> EpisodeMetadata:
        """Drain the queue, finish the bag and write the final metadata (complete unless errors)."""
        if self._closed:
            return self.meta
        if updates:
            self.meta.update(updates)
        self.meta.end_time_ns = self.meta.end_time_ns or time.time_ns()
        self._final = "close"
        self._finish_thread()
        self._sync_meta()
        self.meta.complete = not self.error
        self.meta.error = self.error
        try:
            write_metadata(self.path, self.meta)
        except OSError as e:
            self._record_error(e)
            self.meta.complete = False
            self.meta.error = self.error
        self._closed = True
        return self.meta

    def discard(self) -> None:
        """Stop and delete everything of this episode."""
        self._abort = True
        self._final = "abort"
        self._finish_thread()
        shutil.rmtree(self.path, ignore_errors=True)
        self._closed = True

    def _finish_thread(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def _meta_for_custom_data(self) -> dict[str, Any]:
        d = self.meta.to_dict()
        d["complete"] = not self.error
        d["error"] = self.error
        return d

    def _sync_meta(self) -> None:
        with self._cv:
            self.meta.messages = dict(self.counts)
            self.meta.drops = {k: v for k, v in self.drops.items()}

    # --- writer thread ---------------------------------------------------------------------
    def _record_error(self, e: OSError) -> None:
        if e.errno == errno.ENOSPC:
            msg = f"disk full while writing {self.path}: {e}"
        else:
            msg = f"write error on {self.path}: {e}"
        if not self.error:
            log.error(msg)
            self.error = msg

    def _store(self, topic: str, timestamp: int, data: bytes) -> None:
        """Write one message into the bag (the only place touching storage per message)."""
        assert self._writer is not None
        self._writer.write(self._conns[topic], timestamp, data)

    def _flush(self) -> None:
        """Push the open chunk/transaction to the OS so a killed process loses little."""
        writer = self._writer
        if writer is None or writer.storage is None:
            return
        st = writer.storage
        if hasattr(st, "close_chunk"):  # rosbags McapWriter
            if st.chunk.bio.tell():
                st.close_chunk()
            st.bio.flush()
        elif hasattr(st, "conn"):  # rosbags Sqlite3Writer
            st.conn.commit()

    def _run(self) -> None:
        inflight: collections.deque[tuple[str, int, Any]] = collections.deque()
        max_inflight = 2 * self._workers
        encoding = 0
        last_flush = time.monotonic()
        while True:
            with self._cv:
                while not self._queue and not self._stop and not inflight:
                    self._cv.wait(timeout=self.flush_interval_s / 2)
                    if time.monotonic() - last_flush >= self.flush_interval_s:
                        break
                if self._abort:
                    self._queue.clear()
                    return
                item = self._queue.popleft() if self._queue else None
                if item is not None:
                    self._queued_bytes -= len(item.data)
                done = self._stop and not self._queue
            if item is not None and self.error:
                self._drop(item.topic)
            elif item is not None:
                if item.topic in self._compressed_topics:
                    assert self._pool is not None
                    inflight.append((item.topic, item.timestamp,
                                     self._pool.submit(self._encoder.encode, item.data)))
                    encoding += 1
                else:
                    inflight.append((item.topic, item.timestamp, item.data))
            # Write in arrival order; wait for an encoder only when all workers are busy (or
            # nothing else is queued), so frames are compressed in parallel.
            while inflight and (encoding > max_inflight or item is None or done
                                or _ready(inflight[0][2])):
                topic, stamp, payload = inflight.popleft()
                if isinstance(payload, concurrent.futures.Future):
                    encoding -= 1
                self._write_one(topic, stamp, payload)
            if time.monotonic() - last_flush >= self.flush_interval_s and not self.error:
                try:
                    self._flush()
                except OSError as e:
                    self._record_error(e)
                last_flush = time.monotonic()
            if done and not inflight:
                return

    def _drop(self, topic: str) -> None:
        with self._cv:
            self.drops[topic] += 1

    def _write_one(self, topic: str, stamp: int, payload: Any) -> None:
        if self.error:
            self._drop(topic)
            return
        try:
            data = payload.result() if isinstance(payload, concurrent.futures.Future) else payload
        except Exception as e:  # noqa: BLE001 - a bad frame is reported, not fatal
            log.warning("%s: could not compress a frame (%s); dropped", topic, e)
            self._drop(topic)
            return
        try:
            self._store(topic, stamp, data)
        except OSError as e:
            self._record_error(e)
            self._drop(topic)
            return
        self.counts[topic] += 1
        self.bytes_written += len(data)


def _ready(payload: Any) -> bool:
    return not isinstance(payload, concurrent.futures.Future) or payload.done()


def make_writer_factory(**kwargs: Any) -> Callable[[Path, Sequence[RecordedTopic],
                                                    EpisodeMetadata], EpisodeWriter]:
    """A callable creating opened writers with fixed options (used by the recorder core)."""

    def factory(path: Path, topics: Sequence[RecordedTopic],
                meta: EpisodeMetadata) -> EpisodeWriter:
        return EpisodeWriter(path, topics, meta, **kwargs).open()

    return factory
