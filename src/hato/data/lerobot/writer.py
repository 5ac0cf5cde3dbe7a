"""Write a built hato dataset as a LeRobot v3.0 dataset.

Everything goes into a hidden sibling directory first, which is renamed onto ``out`` only after
the last file is written: an interrupted export leaves no directory that looks like a finished
dataset (a leftover ``.<name>.partial-<pid>`` is safe to delete).
"""

from __future__ import annotations

import os
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hato.data import dataset as hato_dataset
from hato.data.lerobot import features as F
from hato.data.lerobot import meta, video
from hato.data.lerobot.stats import ImageHistogram

CODEBASE_VERSION = "v3.0"
ROBOT_TYPE = "hato_bimanual_ur5e_ability_hand"
DATA_FILE = "data/chunk-000/file-000.parquet"
EPISODES_FILE = "meta/episodes/chunk-000/file-000.parquet"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"


def video_file(key: str) -> str:
    return VIDEO_PATH.format(video_key=key, chunk_index=0, file_index=0)


@dataclass
class ExportConfig:
    fps: int | None = None  # None: the dataset's step rate (it must be a whole number)
    video_codec: str = "auto"  # auto, av1 or h264
    task_text: str | None = None  # one task string for every episode (default: its task name)
    force: bool = False  # replace a non-empty ``out``
    progress: bool = True


@dataclass
class ExportReport:
    out: Path
    episodes: int
    frames: int
    seconds: float
    bytes_written: int
    codec: str
    fps: int

    @property
    def mb_per_s(self) -> float:
        return self.bytes_written / 1e6 / max(self.seconds, 1e-9)


@dataclass
class _Episode:
    """What one episode contributed: its rows of the episodes table and its stats inputs."""

    row: dict[str, Any]
    lowdim: dict[str, np.ndarray] = field(default_factory=dict)
    images: dict[str, ImageHistogram] = field(default_factory=dict)


def export_lerobot(dataset_dir: Path | str, out: Path | str,
                   cfg: ExportConfig | None = None) -> ExportReport:
    """Export ``dataset_dir`` (written by ``hato dataset build``) to ``out``."""
    cfg = cfg or ExportConfig()
    src, out = Path(dataset_dir), Path(out)
    if not src.is_dir():
        raise FileNotFoundError(f"dataset directory {src} does not exist")
    data = hato_dataset.load(src)
    fps = resolve_fps(data.meta["rate_hz"], cfg.fps)
    codec = video.choose_codec(cfg.video_codec)
    check_out(out, src, cfg.force)
    t0 = time.monotonic()
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        frames = _write_all(data, tmp, fps, codec, cfg)
        size = sum(p.stat().st_size for p in tmp.rglob("*") if p.is_file())
        _swap_in(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return ExportReport(out, len(data.episodes), frames, time.monotonic() - t0, size, codec, fps)


def resolve_fps(rate_hz: float, fps: int | None) -> int:
    """The dataset's step rate as LeRobot's integer fps; a different --fps is refused."""
    if abs(rate_hz - round(rate_hz)) > 1e-9:
        raise ValueError(f"the dataset's step rate {rate_hz} Hz is not a whole number, which "
                         "LeRobot's fps must be; rebuild it with `hato dataset build --rate N`")
    if fps is not None and fps != round(rate_hz):
        raise ValueError(f"--fps {fps}: the dataset's steps are {rate_hz:g} Hz apart and an "
                         "export does not resample; rebuild the dataset with "
                         f"`hato dataset build --rate {fps}` instead")
    return int(round(rate_hz))


def check_out(out: Path, src: Path, force: bool) -> None:
    """Refuse an output that would overwrite data by accident."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a directory")
    o, s = out.resolve(), src.resolve()
    if o == s or o in s.parents or s in o.parents:
        raise ValueError(f"--out {out} must lie outside the dataset {src} (and not contain it)")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise ValueError(f"--out {out} exists and is not empty; pass --force to replace it")


def _swap_in(tmp: Path, out: Path) -> None:
    """Put the finished export at ``out`` by renames only (an existing one is removed last)."""
    if not out.exists():
        tmp.rename(out)
        return
    old = out.parent / f".{out.name}.old-{os.getpid()}"
    out.rename(old)
    tmp.rename(out)
    shutil.rmtree(old, ignore_errors=True)


def _task_list(data: hato_dataset.HatoData, cfg: ExportConfig) -> list[str]:
    """The task string of every episode, in episode order."""
    if cfg.task_text is not None and not cfg.task_text.strip():
        raise ValueError("--task-text must not be empty")
    return [cfg.task_text or e.get("task") or "unknown" for e in data.episodes]


def _write_all(data: hato_dataset.HatoData, root: Path, fps: int, codec: str,
               cfg: ExportConfig) -> int:
    import pyarrow.parquet as pq
    from tqdm import tqdm

    fields = data.meta["fields"]
    columns = F.lowdim_columns(fields)
    rgb = [c for c in data.cameras if f"rgb_{c}" in fields]
    depth = [c for c in data.cameras if f"depth_{c}" in fields]
    h, w = data.meta["image_size"]
    if rgb and (h % 2 or w % 2):
        raise ValueError(f"image size {h}x{w}: yuv420p video needs an even height and width")
    ep_tasks = _task_list(data, cfg)
    tasks = list(dict.fromkeys(ep_tasks))
    schema = _data_schema(columns, depth)
    writers = {c: video.VideoWriter(root / video_file(F.rgb_key(c)), codec, fps, h, w)
               for c in rgb}
    (root / DATA_FILE).parent.mkdir(parents=True)
    table_writer = pq.ParquetWriter(root / DATA_FILE, schema, compression="zstd")
    episodes: list[_Episode] = []
    cursor = 0
    try:
        bar = tqdm(range(len(data.episodes)), desc="export", unit="episode",
                   disable=not cfg.progress)
        for e in bar:
            ep = _write_episode(data, e, cursor, fps, tasks.index(ep_tasks[e]), columns, rgb,
                                depth, writers, table_writer, schema)
            ep.row["tasks"] = [ep_tasks[e]]
            episodes.append(ep)
            cursor += ep.row["length"]
    finally:
        table_writer.close()
        for wr in writers.values():
            wr.close()
    _write_meta(data, root, fps, codec, columns, rgb, depth, tasks, episodes, cursor)
    return cursor


def _data_schema(columns: list[F.Column], depth: list[str]) -> Any:
    import pyarrow as pa

    kinds = {"float32": pa.float32(), "int64": pa.int64()}
    cols = [(c.key, pa.list_(kinds[c.dtype], c.shape[0]) if c.shape != (1,) else kinds[c.dtype])
            for c in columns]
    image = pa.struct([("bytes", pa.binary()), ("path", pa.string())])
    cols += [(F.depth_key(c), image) for c in depth]
    cols += [("timestamp", pa.float32())] + [(k, pa.int64()) for k in F.INDEX_KEYS[1:]]
    return pa.schema(cols)


def _write_episode(data: hato_dataset.HatoData, e: int, cursor: int, fps: int, task_index: int,
                   columns: list[F.Column], rgb: list[str], depth: list[str],
                   writers: dict[str, video.VideoWriter], table_writer: Any, schema: Any
                   ) -> _Episode:
    import pyarrow as pa

    sl = data.episode_slice(e)
    n = sl.stop - sl.start
    ep = _Episode(row={"episode_index": e, "length": n})
    cols: dict[str, Any] = {}
    for c in columns:
        x = np.concatenate([np.asarray(data.arrays[s][sl]).reshape(n, -1) for s in c.sources],
                           axis=1).astype(c.dtype)
        ep.lowdim[c.key] = x
        cols[c.key] = (pa.FixedSizeListArray.from_arrays(pa.array(x.ravel()), x.shape[1])
                       if c.shape != (1,) else pa.array(x[:, 0]))
    index = {"timestamp": (np.arange(n) / fps).astype(np.float32),
             "frame_index": np.arange(n, dtype=np.int64),
             "episode_index": np.full(n, e, dtype=np.int64),
             "index": cursor + np.arange(n, dtype=np.int64),
             "task_index": np.full(n, task_index, dtype=np.int64)}
    for k, v in index.items():
        ep.lowdim[k] = v
        cols[k] = pa.array(v)
    for c in depth:
        frames = np.asarray(data.arrays[f"depth_{c}"][sl])
        ep.images[F.depth_key(c)] = _hist(frames, 1, 65536, 1.0)
        cols[F.depth_key(c)] = pa.array(
            [{"bytes": video.encode_depth_png(d), "path": None} for d in frames],
            type=schema.field(F.depth_key(c)).type)
    for c in rgb:
        frames = np.asarray(data.arrays[f"rgb_{c}"][sl])
        ep.images[F.rgb_key(c)] = _hist(frames, 3, 256, 1.0 / 255.0)
        key = F.rgb_key(c)
        ep.row |= {f"videos/{key}/chunk_index": 0, f"videos/{key}/file_index": 0,
                   f"videos/{key}/from_timestamp": writers[c].frames / fps,
                   f"videos/{key}/to_timestamp": (writers[c].frames + n) / fps}
        writers[c].add(frames)
    table_writer.write_table(pa.table({f.name: cols[f.name] for f in schema}, schema=schema))
    ep.row |= {"data/chunk_index": 0, "data/file_index": 0, "dataset_from_index": cursor,
               "dataset_to_index": cursor + n, "meta/episodes/chunk_index": 0,
               "meta/episodes/file_index": 0}
    return ep


def _hist(frames: np.ndarray, channels: int, levels: int, scale: float) -> ImageHistogram:
    hist = ImageHistogram(channels, levels, scale)
    hist.add(frames)
    return hist


def _write_meta(data: hato_dataset.HatoData, root: Path, fps: int, codec: str,
                columns: list[F.Column], rgb: list[str], depth: list[str], tasks: list[str],
                episodes: list[_Episode], frames: int) -> None:
    """info.json, stats.json, tasks, episodes, hato.json and the card (after the frames)."""
    info = {"codebase_version": CODEBASE_VERSION, "robot_type": ROBOT_TYPE,
            "total_episodes": len(episodes), "total_frames": frames, "total_tasks": len(tasks),
            **meta.INFO_DEFAULTS, "fps": fps, "splits": {"train": f"0:{len(episodes)}"},
            "data_path": DATA_PATH, "video_path": VIDEO_PATH if rgb else None,
            "features": meta.info_features(columns, rgb, depth, data.meta["image_size"], codec,
                                           fps)}
    meta.write_episodes(root, episodes, EPISODES_FILE)
    meta.write_tasks(root, tasks)
    meta.write_json(root / "meta" / "stats.json", meta.dataset_stats(episodes))
    meta.write_json(root / "meta" / "hato.json", {
        "source": data.meta, "split": data.split,
        "video_codec": codec, "depth_encoding": "png16", "min_psnr_db": video.MIN_PSNR_DB})
    mapping = F.field_mapping(data.meta["fields"], data.cameras)
    (root / "README.md").write_text(meta.card(data.root.name, info, mapping, tasks, codec))
    meta.write_json(root / "meta" / "info.json", info)
