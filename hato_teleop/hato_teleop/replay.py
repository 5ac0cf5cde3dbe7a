"""The controller stream of a recorded bag, for the quest_reader's ``replay`` source."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hato import rig, topics
from hato.graph import convert
from hato_teleop.oculus import ControllerState


@dataclass
class ReplaySample:
    t_ns: int  # bag time since the first controller message
    side: str
    pose: np.ndarray | None = None
    state: ControllerState | None = None


def _quat_pose(p) -> np.ndarray:
    return convert.pose_to_matrix(p)


def load_controller_stream(path: str | Path) -> list[ReplaySample]:
    """Every quest pose/input message of a rosbag2 (MCAP or sqlite3), in time order."""
    from rosbags.highlevel import AnyReader

    from hato.graph.msgs import typestore

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"replay bag {path} does not exist")
    wanted = {}
    for s in rig.SIDES:
        wanted[topics.quest_pose(s)] = (s, "pose")
        wanted[topics.quest_input(s)] = (s, "input")
    out: list[ReplaySample] = []
    with AnyReader([path], default_typestore=typestore()) as reader:
        conns = [c for c in reader.connections if c.topic in wanted]
        if not conns:
            raise ValueError(f"bag {path} has no Quest controller topics ({sorted(wanted)})")
        for conn, t, raw in reader.messages(connections=conns):
            side, kind = wanted[conn.topic]
            msg = reader.deserialize(raw, conn.msgtype)
            if kind == "pose":
                out.append(ReplaySample(t, side, pose=_quat_pose(msg.pose)))
            else:
                js = np.asarray(msg.thumbstick, dtype=float)
                out.append(ReplaySample(t, side, state=ControllerState(
                    pose=np.eye(4), trigger=float(msg.trigger), grip=float(msg.grip),
                    thumbstick=(float(js[0]), float(js[1])),
                    primary_button=bool(msg.primary_button),
                    secondary_button=bool(msg.secondary_button),
                    thumbstick_pressed=bool(msg.thumbstick_pressed),
                    thumb_rest_touched=bool(msg.thumb_rest_touched),
                    trigger_pressed=bool(msg.trigger_pressed),
                    grip_pressed=bool(msg.grip_pressed))))
    out.sort(key=lambda s: s.t_ns)
    t0 = out[0].t_ns
    for s in out:
        s.t_ns -= t0
    return out
