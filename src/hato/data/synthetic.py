"""Synthetic episode bags with known content, for tests and benchmarks of the data pipeline.

Every message encodes its own index on its topic (joint positions, pose x, touch values, pixel
values), so a consumer can tell exactly which message it picked for a given instant.
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from hato import rig, topics
from hato.recording.episode import CUSTOM_DATA_KEY, EpisodeMetadata, write_metadata
from hato.recording.writer import qos_for


@dataclass
class SynthSpec:
    duration_s: float = 3.0
    start_ns: int = 1_700_000_000_000_000_000
    state_hz: float = 100.0
    command_hz: float = 50.0
    camera_hz: float = 30.0
    quest_hz: float = 60.0
    image_shape: tuple[int, int] = (48, 64)
    cameras: tuple[str, ...] = rig.CAMERAS
    # Trigger held (either side) in this time window (s from start); None: always held.
    engaged: tuple[float, float] | None = None
    # Per-topic start delay (s), e.g. a camera that starts late.
    delays: dict[str, float] = field(default_factory=dict)
    # Arm commands stop changing after this time (s); None: they change throughout.
    command_freeze_s: float | None = None
    compressed: bool = False
    storage: str = "mcap"
    task: str = "slippery_handover"
    seed: int = 0
    offset: float = 0.0  # added to joint values, to tell episodes apart
    # Topic -> indices of its messages written truncated (they do not deserialize), as a damaged
    # storage file or a buggy writer would leave them.
    corrupt: dict[str, tuple[int, ...]] = field(default_factory=dict)


def message_times(spec: SynthSpec, topic: str, rate: float) -> np.ndarray:
    delay = spec.delays.get(topic, 0.0)
    n = int(math.floor((spec.duration_s - delay) * rate)) + 1
    # Deterministic, slightly jittered receive times (up to 30% of a period), never reordered.
    rng = np.random.default_rng(zlib.crc32(topic.encode()))
    jitter = rng.uniform(0.0, 0.3, size=n) / rate
    return (spec.start_ns + np.round((delay + np.arange(n) / rate + jitter) * 1e9)).astype(
        np.int64)


def _header(T: Any, stamp: int, frame: str = "") -> Any:
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=int(stamp // 10**9),
                                                nanosec=int(stamp % 10**9)),
        frame_id=frame)


def _joint_state(T: Any, stamp: int, names: list[str], pos: np.ndarray) -> Any:
    return T["sensor_msgs/msg/JointState"](header=_header(T, stamp), name=names,
                                           position=np.asarray(pos, dtype=np.float64),
                                           velocity=np.zeros(0), effort=np.zeros(0))


def arm_value(i: int, spec: SynthSpec) -> np.ndarray:
    """Arm joint state i: joint j reads offset + i * 1e-3 + j."""
    return spec.offset + i * 1e-3 + np.arange(rig.ARM_DOF)


def hand_value_deg(i: int) -> np.ndarray:
    """Hand joint state i in degrees (inside 0..HAND_UPPER_DEG)."""
    return (i % 80) + np.arange(rig.HAND_DOF)


def command_value(i: int, spec: SynthSpec, t_s: float) -> np.ndarray:
    frozen = spec.command_freeze_s is not None and t_s >= spec.command_freeze_s
    k = int(spec.command_freeze_s * spec.command_hz) if frozen else i
    return spec.offset + 0.5 + k * 1e-3 + np.arange(rig.ARM_DOF)


def pose_value(i: int) -> tuple[np.ndarray, np.ndarray]:
    """EEF pose i: x = i * 1e-3 m; rotation i * 1e-2 rad about z."""
    angle = i * 1e-2
    return (np.array([i * 1e-3, 0.1, 0.2]),
            np.array([0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)]))


def colour_value(i: int) -> int:
    return i % 256


def depth_value(i: int) -> int:
    return 1000 + 3 * i


def write_episode(path: Path | str, typestore: Any, spec: SynthSpec | None = None
                  ) -> EpisodeMetadata:
    """Write one complete synthetic episode bag (with episode.json) and return its metadata."""
    import cv2

    spec = spec or SynthSpec()
    ts, T = typestore, typestore.types
    path = Path(path)
    plugin = StoragePlugin.MCAP if spec.storage == "mcap" else StoragePlugin.SQLITE3
    msgs: list[tuple[int, str, Any, str]] = []
    h, w = spec.image_shape
    for s in rig.SIDES:
        for k, t in enumerate(message_times(spec, topics.arm_joint_states(s), spec.state_hz)):
            msgs.append((t, topics.arm_joint_states(s),
                         _joint_state(T, t, rig.arm_joint_names(s), arm_value(k, spec)), ""))
        for k, t in enumerate(message_times(spec, topics.hand_joint_states(s), spec.state_hz)):
            msgs.append((t, topics.hand_joint_states(s),
                         _joint_state(T, t, rig.hand_joint_names(s),
                                      np.deg2rad(hand_value_deg(k))), ""))
        for k, t in enumerate(message_times(spec, topics.arm_eef_pose(s), spec.state_hz)):
            p, q = pose_value(k)
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))
            msgs.append((t, topics.arm_eef_pose(s), T["geometry_msgs/msg/PoseStamped"](
                header=_header(T, t, f"{s}_base"), pose=pose), ""))
        for k, t in enumerate(message_times(spec, topics.hand_touch(s), spec.state_hz)):
            msgs.append((t, topics.hand_touch(s), T["hato_msgs/msg/TouchArray"](
                header=_header(T, t), finger_names=list(rig.FINGERS),
                sensors_per_finger=rig.TOUCH_PER_FINGER,
                values=np.full(rig.TOUCH_PER_HAND, k % 4096, dtype=np.uint16)), ""))
        for k, t in enumerate(message_times(spec, topics.arm_joint_command(s), spec.command_hz)):
            ts_s = (t - spec.start_ns) * 1e-9
            msgs.append((t, topics.arm_joint_command(s),
                         _joint_state(T, t, rig.arm_joint_names(s),
                                      command_value(k, spec, ts_s)), ""))
        for t in message_times(spec, topics.hand_joint_command(s), spec.command_hz):
            msgs.append((t, topics.hand_joint_command(s),
                         _joint_state(T, t, rig.hand_joint_names(s),
                                      np.deg2rad(np.full(rig.HAND_DOF, 55.0))), ""))
        for t in message_times(spec, topics.quest_input(s), spec.quest_hz):
            ts_s = (t - spec.start_ns) * 1e-9
            held = spec.engaged is None or spec.engaged[0] <= ts_s <= spec.engaged[1]
            msgs.append((t, topics.quest_input(s), T["hato_msgs/msg/ControllerInput"](
                header=_header(T, t), trigger=1.0 if held else 0.0, grip=0.0,
                thumbstick=np.zeros(2, dtype=np.float32), primary_button=False,
                secondary_button=False, thumbstick_pressed=False, thumb_rest_touched=False,
                trigger_pressed=held, grip_pressed=False), ""))
    for cam in spec.cameras:
        for k, t in enumerate(message_times(spec, topics.camera_color(cam), spec.camera_hz)):
            img = np.full((h, w, 3), colour_value(k), dtype=np.uint8)
            msgs.append((t, topics.camera_color(cam), img, "rgb8"))
        for k, t in enumerate(message_times(spec, topics.camera_depth(cam), spec.camera_hz)):
            img = np.full((h, w), depth_value(k), dtype=np.uint16)
            msgs.append((t, topics.camera_depth(cam), img, "16UC1"))
    msgs.sort(key=lambda m: m[0])

    writer = Writer(path, version=9, storage_plugin=plugin)
    writer.open()
    conns: dict[str, Any] = {}
    counts: dict[str, int] = {}
    image_topics = {topics.camera_color(c) for c in spec.cameras} | {
        topics.camera_depth(c) for c in spec.cameras}
    for _, topic, _, _ in msgs:
        if topic in conns:
            continue
        ttype = topics.spec(topic).type
        name = topic
        if spec.compressed and topic in image_topics:
            ttype, name = "sensor_msgs/msg/CompressedImage", f"{topic}/compressed"
        conns[topic] = writer.add_connection(name, ttype, typestore=ts,
                                             offered_qos_profiles=[qos_for(
                                                 topics.spec(topic).qos)])
        counts[topic] = 0
    for stamp, topic, msg, enc in msgs:
        if enc:
            img = msg
            if spec.compressed:
                ext = ".png"
                ok, buf = cv2.imencode(ext, img if enc == "16UC1" else img[:, :, ::-1])
                assert ok
                fmt = f"{enc}; png compressed {'mono16' if enc == '16UC1' else 'bgr8'}"
                msg = T["sensor_msgs/msg/CompressedImage"](header=_header(T, stamp), format=fmt,
                                                           data=buf.reshape(-1))
                mtype = "sensor_msgs/msg/CompressedImage"
            else:
                step = w * (2 if enc == "16UC1" else 3)
                msg = T["sensor_msgs/msg/Image"](
                    header=_header(T, stamp), height=h, width=w, encoding=enc, is_bigendian=0,
                    step=step, data=np.frombuffer(img.tobytes(), dtype=np.uint8))
                mtype = "sensor_msgs/msg/Image"
        else:
            mtype = topics.spec(topic).type
        data = bytes(ts.serialize_cdr(msg, mtype))
        if counts[topic] in spec.corrupt.get(topic, ()):
            data = data[:6]  # the CDR header and two bytes: no field decodes
        writer.write(conns[topic], int(stamp), data)
        counts[topic] += 1
    meta = EpisodeMetadata(name=path.name, task=spec.task, seed=spec.seed, init="default",
                           operator="synthetic", success_detected=True,
                           start_time_ns=spec.start_ns,
                           end_time_ns=spec.start_ns + int(spec.duration_s * 1e9),
                           complete=True, storage=spec.storage,
                           compress_images="png" if spec.compressed else "none",
                           messages=counts, drops={k: 0 for k in counts})
    import json

    writer.set_custom_data(CUSTOM_DATA_KEY, json.dumps(meta.to_dict()))
    writer.close()
    write_metadata(path, meta)
    return meta


def write_mapped_dataset(out: Path | str, episodes: int = 16, steps: int = 30,
                         image_size: tuple[int, int] = (24, 32),
                         cameras: tuple[str, ...] = rig.CAMERAS, test_fraction: float = 0.25,
                         seed: int = 0) -> Path:
    """A built dataset (no bags) whose actions are a known function of the observations.

    Per episode a latent start z (3-D) and a speed c are drawn; the EEF-pose field reads
    A z + c t d (A and the direction d fixed), the hand joints encode c (degrees), touch and
    images are noise, and the action is a fixed linear map of the next state (hand targets
    squashed into 0..1). One observation therefore determines the whole future action chunk,
    and a few episodes cover the latent space, so a policy that learns drives held-out
    ActionMSE far below predicting the training mean.
    """
    from hato.data import build

    out = Path(out)
    rng = np.random.default_rng(seed)
    maps = np.random.default_rng(12345)  # the mapping is the same for every seed
    cfg = build.BuildConfig(image_size=image_size, cameras=cameras, test_fraction=test_fraction,
                            seed=seed, subsets=(2, 4, 8))
    specs = build.field_specs(cfg)
    (out / "data").mkdir(parents=True, exist_ok=False)
    lift = maps.normal(size=(12, 3)) / np.sqrt(3)
    direction = maps.normal(size=12) / np.sqrt(12)
    mix = maps.normal(size=(rig.ACTION_DIM, 12)) / np.sqrt(12)
    hand = np.concatenate([np.arange(6, 12), np.arange(18, 24)])
    cols: dict[str, list[np.ndarray]] = {f: [] for f in specs}
    infos = []
    for e in range(episodes):
        z = rng.uniform(-1.0, 1.0, size=3)
        c = rng.uniform(-1.0, 1.0)
        t = np.arange(steps + 1)[:, None]
        state = lift @ z + 0.05 * c * t * direction
        act = state[1:] @ mix.T
        act[:, hand] = 1.0 / (1.0 + np.exp(-2.0 * act[:, hand]))
        cols["eef_pose"].append(state[:-1])
        cols["hand_joints"].append(np.full((steps, 12), 55.0 + 40.0 * c))
        cols["touch"].append(rng.uniform(200, 400, size=(steps, 60)))
        cols["arm_joints"].append(act[:, np.r_[0:6, 12:18]])
        cols["action"].append(act)
        for f, (shape, dtype) in specs.items():
            if f.startswith("rgb_") or f.startswith("depth_"):
                hi = 256 if dtype == "uint8" else 3000
                cols[f].append(rng.integers(0, hi, size=(steps, *shape)))
        cols["timestamp_ns"].append(np.arange(steps) * 100_000_000)
        cols["episode_index"].append(np.full(steps, e))
        infos.append({"name": f"mapped{e}", "bag": "", "start_ns": 0, "end_ns": 0,
                      "task": "mapped", "seed": 1000 + e, "init": "default",
                      "operator": "synthetic", "success": True, "drops": 0, "index": e,
                      "start": e * steps, "length": steps, "ticks": steps})
    for f, (_, dtype) in specs.items():
        arr = np.concatenate(cols[f]).astype(dtype)
        (out / "data" / f"{f}.bin").write_bytes(np.ascontiguousarray(arr).tobytes())
    build.finish_dataset(out, cfg, specs, infos, [], episodes * steps)
    return out
