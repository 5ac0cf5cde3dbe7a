"""Episode metadata stored beside every bag (``episode.json``) and in its rosbag2 custom_data.

The sidecar is written when the episode starts (``complete: false``) and replaced atomically when
it ends, so a bag left by a crash is recognisable as incomplete without reading it.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

SIDECAR = "episode.json"
CUSTOM_DATA_KEY = "hato.episode"
FORMAT_VERSION = 1


@dataclass
class EpisodeMetadata:
    """What a dataset needs to know about one episode besides its messages."""

    name: str
    task: str = ""
    seed: int | None = None
    init: str = ""
    operator: str = ""
    success_detected: bool | None = None  # from /sim/task_status while recording
    success_marked: bool | None = None  # as the operator marked it on stop
    pickup_detected: bool | None = None
    start_time_ns: int = 0
    end_time_ns: int | None = None
    complete: bool = False
    storage: str = "mcap"
    compress_images: str = "none"
    messages: dict[str, int] = field(default_factory=dict)
    drops: dict[str, int] = field(default_factory=dict)
    error: str = ""
    repaired: bool = False
    extra: dict[str, Any] = field(default_factory=dict)
    format_version: int = FORMAT_VERSION

    @property
    def success(self) -> bool | None:
        """The operator's mark wins over the simulation's detection."""
        return self.success_marked if self.success_marked is not None else self.success_detected

    @property
    def total_drops(self) -> int:
        return int(sum(self.drops.values()))

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EpisodeMetadata:
        known = {f for f in cls.__dataclass_fields__}
        unknown = {k: v for k, v in data.items() if k not in known}
        kwargs = {k: v for k, v in data.items() if k in known}
        if "name" not in kwargs:
            raise ValueError("episode metadata has no 'name'")
        meta = cls(**kwargs)
        meta.extra.update(unknown)
        return meta

    def update(self, values: dict[str, Any]) -> None:
        """Merge operator/CLI supplied values; unknown keys go to ``extra``."""
        for key, value in values.items():
            if key in self.__dataclass_fields__ and key not in ("name", "format_version"):
                setattr(self, key, value)
            else:
                self.extra[key] = value


def write_metadata(bag_dir: Path | str, meta: EpisodeMetadata) -> Path:
    """Atomically (re)write the sidecar; raises OSError (e.g. ENOSPC) to the caller."""
    path = Path(bag_dir) / SIDECAR
    tmp = path.with_suffix(".json.tmp")
    with open(tmp, "w", encoding="utf8") as f:
        json.dump(meta.to_dict(), f, indent=2, sort_keys=True)
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(path)
    return path


def read_metadata(bag_dir: Path | str) -> EpisodeMetadata | None:
    """The sidecar of a bag directory, or None when it has none."""
    path = Path(bag_dir) / SIDECAR
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: unreadable episode metadata ({e})") from e
    return EpisodeMetadata.from_dict(data)
