"""Episode bags -> a training dataset of 10 Hz steps (the paper's data pipeline).

Per step: EEF poses (12: per arm translation + axis-angle), hand joints (12, degrees), touch (60),
arm joints (12, rad), per camera an RGB image (uint8) and a depth image (uint16, mm) resized to
240x320, and the 24-D action in force (rig.ACTION_LAYOUT: arm joint targets in rad, hand targets
normalised 0..1). Observations are the latest message at or before each tick; a step is kept when
every observation exists, none is older than ``max_staleness_s``, a command is in force and teleop
was engaged (see :data:`ENGAGED_MODES`).

The output directory holds one raw C-order array file per field (``data/<field>.bin``) that the
loader memory-maps, plus ``meta.json`` (shapes, dtypes, episode index), ``stats.json`` (the
:class:`~hato.data.normalize.Normalizer` of the training split) and ``split.json``. ``meta.json``
is written last, so a directory without it is an unfinished build.
"""

from __future__ import annotations

import json
import logging
import shutil
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hato import rig, topics
from hato.data import bags
from hato.data.normalize import Normalizer
from hato.data.resample import latest_at_or_before, make_ticks, quat_to_rotvec
from hato.graph.msgs import decode_cdr

log = logging.getLogger(__name__)

FORMAT = "hato-dataset"
FORMAT_VERSION = 1
LOWDIM = ("eef_pose", "hand_joints", "touch", "arm_joints")
IMAGE_KINDS = ("rgb", "depth")
# How "teleop engaged" is decided per step:
#   trigger             either controller's trigger > threshold (the arm clutch is held)
#   command             an arm or hand command in force changed since the previous step
#   trigger_or_command  either of the two (default: keeps hand-only motions with the clutch
#                       released, and works for bags without controller topics)
#   all                 keep every step
ENGAGED_MODES = ("trigger", "command", "trigger_or_command", "all")


@dataclass
class BuildConfig:
    rate_hz: float = rig.CONTROL_RATE_HZ
    cameras: tuple[str, ...] = rig.CAMERAS
    image_size: tuple[int, int] = (rig.NETWORK_IMAGE_HEIGHT, rig.NETWORK_IMAGE_WIDTH)
    fields: tuple[str, ...] = LOWDIM + IMAGE_KINDS
    engaged: str = "trigger_or_command"
    trigger_threshold: float = 0.5
    max_staleness_s: float = 0.5
    test_fraction: float = 0.1
    seed: int = 0
    subsets: tuple[int, ...] = (10, 25, 50, 75, 100)
    include_incomplete: bool = False
    require_success: bool = False

    def validate(self) -> None:
        if not np.isfinite(self.rate_hz) or self.rate_hz <= 0:
            raise ValueError(f"rate_hz must be positive, got {self.rate_hz}")
        bad = [c for c in self.cameras if c not in rig.CAMERAS]
        if bad:
            raise ValueError(f"unknown cameras {bad}; the rig has {rig.CAMERAS}")
        bad = [f for f in self.fields if f not in LOWDIM + IMAGE_KINDS]
        if bad:
            raise ValueError(f"unknown fields {bad}; choose from {LOWDIM + IMAGE_KINDS}")
        h, w = self.image_size
        if h <= 0 or w <= 0:
            raise ValueError(f"image_size must be positive, got {self.image_size}")
        if self.engaged not in ENGAGED_MODES:
            raise ValueError(f"engaged must be one of {ENGAGED_MODES}, got {self.engaged!r}")
        if not 0.0 <= self.test_fraction < 1.0:
            raise ValueError(f"test_fraction must be in [0, 1), got {self.test_fraction}")
        if self.max_staleness_s <= 0:
            raise ValueError("max_staleness_s must be positive")


def field_specs(cfg: BuildConfig) -> dict[str, tuple[tuple[int, ...], str]]:
    """Shape (per step) and dtype of every stored field."""
    h, w = cfg.image_size
    specs: dict[str, tuple[tuple[int, ...], str]] = {}
    dims = {"eef_pose": 2 * rig.EEF_POSE_DIM, "hand_joints": 2 * rig.HAND_DOF,
            "touch": 2 * rig.TOUCH_PER_HAND, "arm_joints": 2 * rig.ARM_DOF}
    for f in LOWDIM:
        if f in cfg.fields:
            specs[f] = ((dims[f],), "float32")
    for cam in cfg.cameras:
        if "rgb" in cfg.fields:
            specs[f"rgb_{cam}"] = ((h, w, 3), "uint8")
        if "depth" in cfg.fields:
            specs[f"depth_{cam}"] = ((h, w), "uint16")
    specs["action"] = ((rig.ACTION_DIM,), "float32")
    specs["timestamp_ns"] = ((), "int64")
    specs["episode_index"] = ((), "int32")
    return specs


# --- reading one bag ---------------------------------------------------------------------------
@dataclass
class Series:
    stamps: np.ndarray  # int64 ns, sorted
    values: np.ndarray | None = None  # (n, d) for state topics; None for images
    msgtype: str = ""


def _ordered(names: Sequence[str], values: np.ndarray, want: list[str], topic: str) -> np.ndarray:
    if len(names) == 0:
        if values.shape[0] < len(want):
            raise ValueError(f"{topic}: {values.shape[0]} positions, expected {len(want)}")
        return values[: len(want)]
    index = {n: i for i, n in enumerate(names)}
    missing = [n for n in want if n not in index]
    if missing:
        raise ValueError(f"{topic}: joint names {missing} missing (got {list(names)})")
    return values[[index[n] for n in want]]


class Undecodable(Exception):
    """A message that does not deserialize: it is skipped, named and counted, not fatal."""


def _deserialize(ts: Any, raw: bytes, msgtype: str) -> Any:
    try:
        return decode_cdr(raw, msgtype, ts)
    except Exception as e:  # noqa: BLE001 - whatever the decoder raises
        raise Undecodable(f"{type(e).__name__}: {e}") from e


def _decode_state(ts: Any, topic: str, msgtype: str, raw: bytes, want: list[str] | None
                  ) -> np.ndarray:
    msg = _deserialize(ts, raw, msgtype)
    if msgtype == "sensor_msgs/msg/JointState":
        pos = np.asarray(msg.position, dtype=np.float64)
        return _ordered(list(msg.name), pos, want or [], topic)
    if msgtype == "geometry_msgs/msg/PoseStamped":
        p, o = msg.pose.position, msg.pose.orientation
        return np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w])
    if msgtype == "hato_msgs/msg/TouchArray":
        vals = np.asarray(msg.values, dtype=np.float64)
        if vals.shape[0] != rig.TOUCH_PER_HAND:
            raise ValueError(f"{topic}: {vals.shape[0]} touch values, expected "
                             f"{rig.TOUCH_PER_HAND}")
        return vals
    if msgtype == "hato_msgs/msg/ControllerInput":
        return np.array([msg.trigger])
    raise ValueError(f"{topic}: unexpected type {msgtype}")


def _state_topics(cfg: BuildConfig) -> dict[str, list[str] | None]:
    """Topic -> joint names wanted (None where not a JointState)."""
    out: dict[str, list[str] | None] = {}
    for s in rig.SIDES:
        if "eef_pose" in cfg.fields:
            out[topics.arm_eef_pose(s)] = None
        if "arm_joints" in cfg.fields:
            out[topics.arm_joint_states(s)] = rig.arm_joint_names(s)
        if "hand_joints" in cfg.fields:
            out[topics.hand_joint_states(s)] = rig.hand_joint_names(s)
        if "touch" in cfg.fields:
            out[topics.hand_touch(s)] = None
        out[topics.arm_joint_command(s)] = rig.arm_joint_names(s)
        out[topics.hand_joint_command(s)] = rig.hand_joint_names(s)
        out[topics.quest_input(s)] = None
    return out


def _image_topics(cfg: BuildConfig) -> dict[str, str]:
    """Stored field -> raw image topic."""
    out = {}
    for cam in cfg.cameras:
        if "rgb" in cfg.fields:
            out[f"rgb_{cam}"] = topics.camera_color(cam)
        if "depth" in cfg.fields:
            out[f"depth_{cam}"] = topics.camera_depth(cam)
    return out


@dataclass
class EpisodeResult:
    arrays: dict[str, np.ndarray]
    steps_total: int
    steps_kept: int
    info: dict[str, Any] = field(default_factory=dict)
    bytes_read: int = 0
    undecodable: list[dict[str, Any]] = field(default_factory=list)  # topic, stamp_ns, error


def _resize(img: np.ndarray, size: tuple[int, int], depth: bool) -> np.ndarray:
    import cv2

    h, w = size
    if img.shape[:2] == (h, w):
        return img
    interp = cv2.INTER_NEAREST if depth else cv2.INTER_AREA
    return cv2.resize(img, (w, h), interpolation=interp)


def extract_episode(path: Path | str, cfg: BuildConfig, typestore: Any = None) -> EpisodeResult:
    """Resample one episode bag; raises BagError/ValueError naming the bag on any problem."""
    from hato.data.typestore import get_typestore

    ts = typestore or get_typestore()
    path = Path(path)
    meta = bags.episode_metadata(path)
    if meta is not None and not meta.complete and not cfg.include_incomplete:
        raise bags.BagError(f"{path}: episode incomplete ({meta.error or 'not closed'})")
    if cfg.require_success and meta is not None and meta.success is False:
        raise bags.BagError(f"{path}: episode not successful")
    reader = bags.open_reader(path)
    try:
        conns = {c.topic: c for c in reader.connections}
        state_want = _state_topics(cfg)
        img_fields = _image_topics(cfg)
        # Pass 1: every state topic, decoded.
        raw_state: dict[str, tuple[list[int], list[np.ndarray]]] = {}
        state_conns = [conns[t] for t in state_want if t in conns]
        nbytes = 0
        undecodable: list[dict[str, Any]] = []
        for conn, stamp, raw in reader.messages(connections=state_conns):
            nbytes += len(raw)
            try:
                value = _decode_state(ts, conn.topic, conn.msgtype, raw, state_want[conn.topic])
            except Undecodable as e:  # skipped: the samples around it carry the series
                undecodable.append({"topic": conn.topic, "stamp_ns": int(stamp), "error": str(e)})
                continue
            st, vals = raw_state.setdefault(conn.topic, ([], []))
            st.append(stamp)
            vals.append(value)
        series: dict[str, Series] = {}
        for t, (st, vals) in raw_state.items():
            order = np.argsort(np.asarray(st, dtype=np.int64), kind="stable")
            series[t] = Series(np.asarray(st, dtype=np.int64)[order], np.stack(vals)[order])
        img_conn: dict[str, Any] = {}
        for fname, t in img_fields.items():
            c = conns.get(t) or conns.get(f"{t}/compressed")
            if c is None:
                raise bags.BagError(f"{path}: camera topic {t} (or {t}/compressed) not recorded")
            img_conn[fname] = c
        by_id = {c.id: f for f, c in img_conn.items()}

        commands = [f(s) for s in rig.SIDES for f in (topics.arm_joint_command,
                                                       topics.hand_joint_command)]
        quest = {topics.quest_input(s) for s in rig.SIDES}
        required_obs = [t for t in state_want if t not in quest and t not in commands]
        missing = [t for t in required_obs + commands if t not in series]
        if missing:
            raise bags.BagError(f"{path}: no messages on {sorted(missing)}")
        # The clock runs from the moment every state observation and command exists; images
        # that start later only remove leading steps (their staleness check below).
        start = max(int(series[k].stamps[0]) for k in required_obs + commands)
        end = max(int(series[k].stamps[-1]) for k in required_obs)
        ticks = make_ticks(start, end, cfg.rate_hz)
        n = ticks.size
        if n == 0:
            raise bags.BagError(f"{path}: no instant where every observation and command exist")
        idx = {k: latest_at_or_before(series[k].stamps, ticks) for k in series}
        stale_ns = int(cfg.max_staleness_s * 1e9)
        keep = np.ones(n, dtype=bool)
        for k in required_obs:
            i = idx[k]
            keep &= i >= 0
            keep &= (ticks - series[k].stamps[np.maximum(i, 0)]) <= stale_ns
        # The action in force at every tick, and at the tick before (for "changed").
        action = np.zeros((n, rig.ACTION_DIM))
        prev_ticks = ticks - int(round(1e9 / cfg.rate_hz))
        prev_action = np.zeros((n, rig.ACTION_DIM))
        sl = rig.action_slices()
        for s in rig.SIDES:
            arm, hand = series[topics.arm_joint_command(s)], series[topics.hand_joint_command(s)]
            ia, ih = idx[topics.arm_joint_command(s)], idx[topics.hand_joint_command(s)]
            action[:, sl[f"{s}_arm"]] = arm.values[ia]
            action[:, sl[f"{s}_hand"]] = rig.hand_deg_to_norm(np.rad2deg(hand.values[ih]))
            pa = np.maximum(latest_at_or_before(arm.stamps, prev_ticks), 0)
            ph = np.maximum(latest_at_or_before(hand.stamps, prev_ticks), 0)
            prev_action[:, sl[f"{s}_arm"]] = arm.values[pa]
            prev_action[:, sl[f"{s}_hand"]] = rig.hand_deg_to_norm(np.rad2deg(hand.values[ph]))
        changed = np.any(np.abs(action - prev_action) > 1e-6, axis=1)
        trig = np.zeros(n, dtype=bool)
        for q in sorted(quest):
            if q in series:
                i = idx[q]
                trig |= (i >= 0) & (series[q].values[np.maximum(i, 0), 0] > cfg.trigger_threshold)
        engaged = {"trigger": trig, "command": changed, "trigger_or_command": trig | changed,
                   "all": np.ones(n, dtype=bool)}[cfg.engaged]
        keep &= engaged
        if not np.all(np.isfinite(action[keep])):
            raise bags.BagError(f"{path}: non-finite command values")
        steps = np.nonzero(keep)[0]
        out: dict[str, np.ndarray] = {}
        m = steps.size
        if "eef_pose" in cfg.fields:
            poses = []
            for s in rig.SIDES:
                v = series[topics.arm_eef_pose(s)].values[idx[topics.arm_eef_pose(s)][steps]]
                poses += [v[:, :3], quat_to_rotvec(v[:, 3:]) if m else np.zeros((0, 3))]
            out["eef_pose"] = np.concatenate(poses, axis=1).astype(np.float32)
        if "hand_joints" in cfg.fields:
            out["hand_joints"] = np.concatenate(
                [np.rad2deg(series[topics.hand_joint_states(s)].values[
                    idx[topics.hand_joint_states(s)][steps]]) for s in rig.SIDES], axis=1
            ).astype(np.float32)
        if "touch" in cfg.fields:
            out["touch"] = np.concatenate(
                [series[topics.hand_touch(s)].values[idx[topics.hand_touch(s)][steps]]
                 for s in rig.SIDES], axis=1).astype(np.float32)
        if "arm_joints" in cfg.fields:
            out["arm_joints"] = np.concatenate(
                [series[topics.arm_joint_states(s)].values[idx[topics.arm_joint_states(s)][steps]]
                 for s in rig.SIDES], axis=1).astype(np.float32)
        for k in LOWDIM:
            if k in out and not np.all(np.isfinite(out[k])):
                raise bags.BagError(f"{path}: non-finite values in {k}")
        out["action"] = action[steps].astype(np.float32)
        out["timestamp_ns"] = ticks[steps]
        # One streaming pass over the images: message j is the latest at or before every tick
        # in [stamp_j, stamp_j+1); it is decoded only when a kept, non-stale step uses it.
        h, w = cfg.image_size
        row_of_tick = np.full(n, -1, dtype=np.int64)
        row_of_tick[steps] = np.arange(m)
        img_ok = {f: np.zeros(m, dtype=bool) for f in img_fields}
        for f in img_fields:
            shape = (m, h, w, 3) if f.startswith("rgb_") else (m, h, w)
            out[f] = np.zeros(shape, dtype=np.uint8 if f.startswith("rgb_") else np.uint16)

        def emit(f: str, conn: Any, stamp: int, raw: bytes, next_stamp: int | None) -> None:
            lo = int(np.searchsorted(ticks, stamp, side="left"))
            hi = n if next_stamp is None else int(np.searchsorted(ticks, next_stamp, "left"))
            if hi <= lo:
                return
            t = np.arange(lo, hi)
            rows = row_of_tick[t]
            sel = (rows >= 0) & (ticks[t] - stamp <= stale_ns)
            if not np.any(sel):
                return
            try:
                img = bags.decode_image(_deserialize(ts, raw, conn.msgtype), conn.msgtype)
            except (Undecodable, ValueError) as e:  # its steps are dropped: no image for them
                undecodable.append({"topic": conn.topic, "stamp_ns": int(stamp), "error": str(e)})
                return
            depth = f.startswith("depth_")
            if depth and img.dtype != np.uint16:
                raise bags.BagError(f"{path}: {conn.topic} is not 16-bit depth")
            if not depth and (img.ndim != 3 or img.dtype != np.uint8):
                raise bags.BagError(f"{path}: {conn.topic} is not 8-bit colour")
            out[f][rows[sel]] = _resize(img, (h, w), depth)
            img_ok[f][rows[sel]] = True
            source_size.setdefault(f.split("_", 1)[1], list(img.shape[:2]))

        source_size: dict[str, list[int]] = {}  # camera -> the size it was recorded at
        pending: dict[str, tuple[Any, int, bytes]] = {}
        for conn, stamp, raw in reader.messages(connections=list(img_conn.values())):
            nbytes += len(raw)
            f = by_id[conn.id]
            if f in pending:
                pconn, pstamp, praw = pending[f]
                if stamp < pstamp:
                    raise bags.BagError(f"{path}: {conn.topic} timestamps go backwards")
                emit(f, pconn, pstamp, praw, stamp)
            pending[f] = (conn, stamp, raw)
        for f, (pconn, pstamp, praw) in pending.items():
            emit(f, pconn, pstamp, praw, None)
        silent = sorted(img_fields[f] for f in img_fields if f not in pending)
        if silent:
            raise bags.BagError(f"{path}: no messages on {silent} (use --cameras/--fields to "
                                "build without them)")
        if img_fields:
            ok = np.all(np.stack([img_ok[f] for f in img_fields]), axis=0)
            if not np.all(ok):
                out = {k: v[ok] for k, v in out.items()}
                m = int(ok.sum())
        info = {"name": meta.name if meta else path.name, "bag": str(path),
                "start_ns": int(start), "end_ns": int(end),
                "task": meta.task if meta else "", "seed": meta.seed if meta else None,
                "init": meta.init if meta else "", "operator": meta.operator if meta else "",
                "success": meta.success if meta else None,
                "drops": meta.total_drops if meta else 0, "source_image_size": source_size}
    finally:
        reader.close()
    return EpisodeResult(out, n, int(m), info, nbytes, undecodable)


# --- split ------------------------------------------------------------------------------------
def make_split(n_episodes: int, test_fraction: float, seed: int, subsets: Iterable[int]
               ) -> dict[str, Any]:
    """Seeded split of whole episodes; nested training subsets (each a prefix of one order)."""
    rng = np.random.default_rng(seed)
    order = rng.permutation(n_episodes)
    n_test = int(round(n_episodes * test_fraction))
    if n_episodes > 1 and test_fraction > 0:
        n_test = max(1, min(n_test, n_episodes - 1))
    test = sorted(int(i) for i in order[:n_test])
    train_order = [int(i) for i in order[n_test:]]
    subs = {str(k): sorted(train_order[:k]) for k in sorted(set(subsets)) if k <= len(train_order)}
    subs[str(len(train_order))] = sorted(train_order)
    return {"seed": seed, "test_fraction": test_fraction, "train": sorted(train_order),
            "test": test, "train_order": train_order, "subsets": subs}


# --- building ---------------------------------------------------------------------------------
@dataclass
class BuildReport:
    out: Path
    episodes: int
    steps: int
    skipped: list[dict[str, str]]
    bytes_read: int
    seconds: float
    undecodable: list[dict[str, Any]] = field(default_factory=list)  # bag, topic, stamp, error

    @property
    def mb_per_s(self) -> float:
        return self.bytes_read / 2**20 / max(self.seconds, 1e-9)


def build_dataset(
    bag_paths: Iterable[Path | str],
    out: Path | str,
    cfg: BuildConfig | None = None,
    *,
    typestore: Any = None,
    overwrite: bool = False,
    progress: bool = True,
    report: Callable[[str], None] | None = None,
) -> BuildReport:
    """Build the dataset directory ``out`` from episode bags (or directories of them)."""
    cfg = cfg or BuildConfig()
    cfg.validate()
    say = report or (lambda s: log.warning(s))
    out = Path(out)
    if out.exists():
        if not overwrite and any(out.iterdir()):
            raise FileExistsError(f"{out} exists and is not empty (use overwrite)")
        shutil.rmtree(out)
    paths = bags.find_bags(bag_paths)
    if not paths:
        raise ValueError("no episode bags found")
    specs = field_specs(cfg)
    (out / "data").mkdir(parents=True)
    files = {f: open(out / "data" / f"{f}.bin", "wb") for f in specs}
    episodes: list[dict[str, Any]] = []
    skipped: list[dict[str, str]] = []
    undecodable: list[dict[str, Any]] = []
    t0 = time.monotonic()
    total_bytes = 0
    cursor = 0
    try:
        from tqdm import tqdm

        it = tqdm(paths, desc="episodes", unit="bag", disable=not progress)
        for p in it:
            try:
                res = extract_episode(p, cfg, typestore)
            except Exception as e:  # noqa: BLE001 - any broken bag is reported and skipped
                reason = str(e) if isinstance(e, bags.BagError) else f"{type(e).__name__}: {e}"
                say(f"skipped {p}: {reason}")
                skipped.append({"bag": str(p), "reason": reason})
                continue
            total_bytes += res.bytes_read
            if res.undecodable:
                undecodable += [{"bag": str(p), **u} for u in res.undecodable]
                say(f"{p}: skipped {len(res.undecodable)} messages that do not decode: "
                    + "; ".join(f"{u['topic']} at {u['stamp_ns']} ns ({u['error']})"
                                for u in res.undecodable[:5])
                    + (" ..." if len(res.undecodable) > 5 else ""))
            if res.steps_kept == 0:
                say(f"skipped {p}: no engaged steps")
                skipped.append({"bag": str(p), "reason": "no engaged steps"})
                continue
            ei = len(episodes)
            res.arrays["episode_index"] = np.full(res.steps_kept, ei, dtype=np.int32)
            for f, (shape, dtype) in specs.items():
                arr = np.ascontiguousarray(res.arrays[f], dtype=dtype)
                assert arr.shape[1:] == shape, (f, arr.shape, shape)
                files[f].write(arr.tobytes())
            episodes.append({**res.info, "index": ei, "start": cursor,
                             "length": res.steps_kept, "ticks": res.steps_total})
            cursor += res.steps_kept
    finally:
        for fh in files.values():
            fh.close()
    if not episodes:
        shutil.rmtree(out, ignore_errors=True)
        raise ValueError(f"no usable episodes ({len(skipped)} skipped)")
    finish_dataset(out, cfg, specs, episodes, skipped, cursor, undecodable)
    return BuildReport(out, len(episodes), cursor, skipped, total_bytes, time.monotonic() - t0,
                       undecodable)


def finish_dataset(out: Path, cfg: BuildConfig, specs: dict[str, tuple[tuple[int, ...], str]],
                   episodes: list[dict[str, Any]], skipped: list[dict[str, str]],
                   num_steps: int, undecodable: list[dict[str, Any]] | None = None) -> None:
    """Split, statistics and meta.json (last) for field files already written under out/data."""
    cursor = num_steps
    split = make_split(len(episodes), cfg.test_fraction, cfg.seed, cfg.subsets)
    arrays = open_arrays(out, specs, cursor)
    train_rows = np.concatenate([np.arange(episodes[i]["start"],
                                           episodes[i]["start"] + episodes[i]["length"])
                                 for i in split["train"]])
    stat_fields = [f for f in LOWDIM if f in specs] + ["action"]
    normalizer = Normalizer.compute({f: arrays[f][train_rows] for f in stat_fields})
    normalizer.save(out / "stats.json")
    (out / "split.json").write_text(json.dumps(split, indent=1))
    meta = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "num_steps": cursor,
        "rate_hz": cfg.rate_hz,
        "cameras": list(cfg.cameras),
        "image_size": list(cfg.image_size),
        "fields": {f: {"shape": list(s), "dtype": d} for f, (s, d) in specs.items()},
        "action_layout": [[n, k] for n, k in rig.ACTION_LAYOUT],
        "episodes": episodes,
        "skipped": skipped,
        "undecodable_messages": undecodable or [],
        "config": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cfg).items()},
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    tmp = out / "meta.json.tmp"
    tmp.write_text(json.dumps(meta, indent=1))
    tmp.replace(out / "meta.json")


def open_arrays(root: Path | str, specs: dict[str, tuple[tuple[int, ...], str]], n: int
                ) -> dict[str, np.ndarray]:
    """Read-only memory maps of every field file."""
    out = {}
    for f, (shape, dtype) in specs.items():
        path = Path(root) / "data" / f"{f}.bin"
        expected = n * int(np.prod(shape, dtype=np.int64)) * np.dtype(dtype).itemsize
        if path.stat().st_size != expected:
            raise ValueError(f"{path}: size {path.stat().st_size} != expected {expected}")
        out[f] = (np.memmap(path, dtype=dtype, mode="r", shape=(n, *shape)) if n
                  else np.zeros((0, *shape), dtype=dtype))
    return out
