"""The ``meta/`` files and the dataset card of an export, written once every frame is out."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from hato.data.lerobot import features as F
from hato.data.lerobot.stats import ImageHistogram, to_json, vector_stats

INFO_DEFAULTS = {"chunks_size": 1000, "data_files_size_in_mb": 100,
                 "video_files_size_in_mb": 200}


def info_features(columns: list[F.Column], rgb: list[str], depth: list[str], hw: list[int],
                  codec: str, fps: int) -> dict[str, Any]:
    """info.json ``features``: vectors, cameras (video), depth (image) and the index columns."""
    h, w = hw
    out: dict[str, Any] = {c.key: {"dtype": c.dtype, "shape": list(c.shape), "names": c.names}
                           for c in columns}
    for cam in rgb:
        out[F.rgb_key(cam)] = {"dtype": "video", "shape": [h, w, 3],
                               "names": ["height", "width", "channels"],
                               "info": F.video_info(h, w, codec, fps)}
    for cam in depth:
        out[F.depth_key(cam)] = {"dtype": "image", "shape": [h, w, 1],
                                 "names": ["height", "width", "channels"]}
    return out | F.index_features()


def dataset_stats(episodes: list[Any]) -> dict[str, dict[str, Any]]:
    """meta/stats.json over every frame of every episode."""
    out: dict[str, dict[str, Any]] = {}
    for key in episodes[0].lowdim:
        out[key] = to_json(vector_stats(np.concatenate([e.lowdim[key] for e in episodes])))
    for key, first in episodes[0].images.items():
        total = ImageHistogram(first.counts.shape[0], first.counts.shape[1], first.scale)
        for e in episodes:
            total.merge(e.images[key])
        out[key] = to_json(total.stats())
    return out


def episode_stats_columns(ep: Any) -> dict[str, Any]:
    """The ``stats/<feature>/<stat>`` columns of one row of the episodes table."""
    stats = {k: to_json(vector_stats(v)) for k, v in ep.lowdim.items()}
    stats |= {k: to_json(h.stats()) for k, h in ep.images.items()}
    return {f"stats/{k}/{s}": v for k, st in stats.items() for s, v in st.items()}


def write_episodes(root: Path, episodes: list[Any], path: str) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = [e.row | episode_stats_columns(e) for e in episodes]
    table = pa.Table.from_pylist(rows)
    (root / path).parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, root / path)


def write_tasks(root: Path, tasks: list[str]) -> None:
    """meta/tasks.parquet: task_index per task, the task string as the (pandas) index."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode",
                            "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [{"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
                     "numpy_type": "int64", "metadata": None},
                    {"name": "task", "field_name": "task", "pandas_type": "unicode",
                     "numpy_type": "object", "metadata": None}],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    schema = pa.schema([("task_index", pa.int64()), ("task", pa.string())],
                       metadata={b"pandas": json.dumps(pandas_meta).encode()})
    table = pa.table({"task_index": list(range(len(tasks))), "task": tasks}, schema=schema)
    pq.write_table(table, root / "meta" / "tasks.parquet")


def write_json(path: Path, obj: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=2) + "\n")


def card(name: str, info: dict[str, Any], mapping: list[tuple[str, str]], tasks: list[str],
         codec: str) -> str:
    """README.md: Hub front matter, what the dataset holds and where each field came from."""
    by_key: dict[str, list[str]] = {}
    for src, key in mapping:
        by_key.setdefault(key, []).append(src)
    rows = "\n".join(
        f"| `{k}` | {f['dtype']} | {tuple(f['shape'])} | "
        f"{', '.join(f'`{s}`' for s in by_key.get(k, [])) or '-'} |"
        for k, f in info["features"].items())
    task_lines = "\n".join(f"- `{t}`" for t in tasks)
    return f"""---
license: apache-2.0
task_categories:
- robotics
tags:
- LeRobot
- hato
- bimanual
- tactile
configs:
- config_name: default
  data_files: data/*/*.parquet
---

# {name}

Bimanual visuotactile demonstrations from the HATO rig (two UR5e arms, two Psyonic Ability
Hands with 60 touch sensors, RGB-D cameras), exported from a hato dataset with
`hato dataset export --format lerobot` as a LeRobot {info['codebase_version']} dataset.

- {info['total_episodes']} episodes, {info['total_frames']} frames at {info['fps']} fps
- colour: {codec} video (yuv420p, lossy); depth: 16-bit PNG frames in millimetres (lossless)
- the hato train/test split, the source episodes' metadata and the build settings are in
  `meta/hato.json`

## Tasks

{task_lines}

## Features

| key | dtype | shape | hato field(s) |
|---|---|---|---|
{rows}

Element names of every vector are in `meta/info.json` (`features.<key>.names`). Actions follow
the rig's 24-D layout: left arm joints (rad), left hand (0..1), right arm joints (rad), right
hand (0..1).
"""
