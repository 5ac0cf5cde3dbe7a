"""A one-page look at an episode: camera frames over time and plots of joints, commands, touch.

Meant for checking a recording at a glance (did every camera record, do the commands follow the
operator, did the fingers touch) without ROS tools.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hato import rig, topics
from hato.data import bags
from hato.graph.msgs import decode_cdr


def _collect(path: Path, ts: Any, frames: int) -> dict[str, Any]:
    reader = bags.open_reader(path)
    series: dict[str, tuple[list[int], list[np.ndarray]]] = {}
    cams: dict[str, list[tuple[int, bytes, str]]] = {}
    image_topics = {}
    for cam in rig.CAMERAS:
        for kind, t in (("color", topics.camera_color(cam)), ("depth", topics.camera_depth(cam))):
            image_topics[t] = (cam, kind)
            image_topics[f"{t}/compressed"] = (cam, kind)
    try:
        counts = {c.topic: c.msgcount for c in reader.connections}
        want_idx: dict[str, set[int]] = {}
        for t, n in counts.items():
            if t in image_topics and n:
                want_idx[t] = set(np.linspace(0, n - 1, min(frames, n)).round().astype(int))
        seen: dict[str, int] = {}
        t0 = reader.start_time if reader.message_count else 0
        for conn, stamp, raw in reader.messages():
            if conn.topic in image_topics:
                k = seen.get(conn.topic, 0)
                seen[conn.topic] = k + 1
                if k in want_idx.get(conn.topic, ()):
                    cams.setdefault(conn.topic, []).append((stamp - t0, raw, conn.msgtype))
                continue
            if conn.msgtype not in ("sensor_msgs/msg/JointState", "hato_msgs/msg/TouchArray",
                                    "hato_msgs/msg/ControllerInput"):
                continue
            msg = decode_cdr(raw, conn.msgtype, ts)
            if conn.msgtype.endswith("JointState"):
                v = np.asarray(msg.position, dtype=float)
            elif conn.msgtype.endswith("TouchArray"):
                v = np.asarray(msg.values, dtype=float)
            else:
                v = np.array([msg.trigger, msg.grip])
            st, vals = series.setdefault(conn.topic, ([], []))
            st.append(stamp - t0)
            vals.append(v)
    finally:
        reader.close()
    return {"series": series, "cams": cams, "image_topics": image_topics}


def render(path: Path | str, out: Path | str | None = None, frames: int = 8,
           typestore: Any = None) -> Path:
    """Write a PNG contact sheet + plots for the episode bag at ``path``; returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hato.data.typestore import get_typestore

    ts = typestore or get_typestore()
    path = Path(path)
    out = Path(out) if out else path.with_name(path.name + ".view.png")
    data = _collect(path, ts, frames)
    rows_img = sorted(data["cams"])
    plots = [
        ("arm joints (rad)", [topics.arm_joint_states(s) for s in rig.SIDES]),
        ("arm commands (rad)", [topics.arm_joint_command(s) for s in rig.SIDES]),
        ("hand joints (deg)", [topics.hand_joint_states(s) for s in rig.SIDES]),
        ("hand commands (deg)", [topics.hand_joint_command(s) for s in rig.SIDES]),
        ("touch (sum per hand)", [topics.hand_touch(s) for s in rig.SIDES]),
        ("controller trigger / grip", [topics.quest_input(s) for s in rig.SIDES]),
    ]
    plots = [(title, [t for t in ts_ if t in data["series"]]) for title, ts_ in plots]
    plots = [p for p in plots if p[1]]
    n_rows = len(rows_img) + len(plots)
    if n_rows == 0:
        raise ValueError(f"{path}: nothing to show (no camera, joint or touch topics)")
    fig = plt.figure(figsize=(2.2 * frames, 1.6 * len(rows_img) + 2.2 * len(plots) + 0.5))
    grid = fig.add_gridspec(n_rows, frames,
                            height_ratios=[1.6] * len(rows_img) + [2.2] * len(plots))
    meta = bags.episode_metadata(path)
    title = path.name if meta is None else (
        f"{meta.name}  task={meta.task or '-'} seed={meta.seed} success={meta.success} "
        f"drops={meta.total_drops} complete={meta.complete}")
    fig.suptitle(title, fontsize=10)
    for r, topic in enumerate(rows_img):
        cam, kind = data["image_topics"][topic]
        for c, (t, raw, mtype) in enumerate(data["cams"][topic][:frames]):
            ax = fig.add_subplot(grid[r, c])
            img = bags.decode_image(decode_cdr(raw, mtype, ts), mtype)
            ax.imshow(img, cmap="viridis" if kind == "depth" else None)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{t * 1e-9:.1f}s", fontsize=7)
            if c == 0:
                ax.set_ylabel(f"{cam}\n{kind}", fontsize=7)
    for k, (title, tlist) in enumerate(plots):
        ax = fig.add_subplot(grid[len(rows_img) + k, :])
        for t in tlist:
            st, vals = data["series"][t]
            x = np.asarray(st) * 1e-9
            width = max(len(v) for v in vals)
            y = np.stack([np.pad(v, (0, width - len(v)), constant_values=np.nan) for v in vals])
            if "hand" in t and "touch" not in t:
                y = np.rad2deg(y)
            if t.endswith("touch"):
                y = y.sum(axis=1, keepdims=True)
            side = t.split("/")[1].split("_")[0] if t.startswith("/quest") else t.split("_")[0][1:]
            for j in range(y.shape[1]):
                ax.plot(x, y[:, j], lw=0.8, label=f"{side} {j}" if y.shape[1] > 1 else side,
                        linestyle="-" if side == "left" else "--")
        ax.set_title(title, fontsize=8, loc="left")
        ax.tick_params(labelsize=7)
        ax.set_xlabel("s", fontsize=7)
        if k == 0:
            ax.legend(fontsize=6, ncol=6, loc="upper right")
    fig.tight_layout(rect=(0, 0, 1, 0.985))
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out
