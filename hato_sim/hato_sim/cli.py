"""``hato sim ...`` subcommands: look at the simulated scene without starting a graph."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from hato import rig


def colourise_depth(depth_mm: np.ndarray, near_mm: int = 200, far_mm: int = 2500) -> np.ndarray:
    """Depth (uint16 mm) to an RGB picture: near is warm, far is cold, no return is black."""
    import cv2

    d = depth_mm.astype(np.float32)
    norm = np.clip((d - near_mm) / float(far_mm - near_mm), 0.0, 1.0)
    img = cv2.applyColorMap((255 * (1.0 - norm)).astype(np.uint8), cv2.COLORMAP_JET)
    img[depth_mm == 0] = 0
    return img[:, :, ::-1]  # BGR -> RGB


def look_at_workspace(sim) -> None:
    """Move both hands (scripted) over the task objects, fingers down, so that the wrist cameras
    see the workspace rather than the room."""
    from hato_sim import layout, scripted

    for side, dx in (("left", 0.12), ("right", -0.12)):
        c = np.array([layout.WORKSPACE_CENTER[0] + dx, layout.WORKSPACE_CENTER[1] + 0.08,
                      layout.TABLE_TOP_Z + 0.38])
        palm = np.array([0.0, -1.0, 0.0])  # palms face forward, fingers point down
        q = scripted.reach(sim, side, scripted.look_down_pose(c, palm))
        scripted.move_arm(sim, side, q, 2.0)
    sim.step(100)


def write_views(task: str, seed: int, out: Path, init: str = "default", height: int = 480,
                width: int = 640, settle_s: float = 0.0, ready: bool = False) -> list[Path]:
    """Render every camera after a reset and write colour and depth PNGs; returns the paths."""
    import cv2

    from hato_sim.sim import Sim

    out.mkdir(parents=True, exist_ok=True)
    sim = Sim(task, seed, init, camera_height=height, camera_width=width)
    try:
        if settle_s > 0:
            sim.step(int(settle_s / sim.timestep))
        if ready:
            look_at_workspace(sim)
        paths = []
        for cam in rig.CAMERAS:
            rgb, depth = sim.render(cam)
            p = out / f"{task}_{seed}_{cam}_color.png"
            cv2.imwrite(str(p), rgb[:, :, ::-1])
            q = out / f"{task}_{seed}_{cam}_depth.png"
            cv2.imwrite(str(q), colourise_depth(depth)[:, :, ::-1])
            paths += [p, q]
        return paths
    finally:
        sim.close()


def _view(args: argparse.Namespace) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    from hato_sim.tasks import TASKS

    if args.task not in TASKS:
        print(f"hato sim view: unknown task {args.task!r}; known: {', '.join(sorted(TASKS))}")
        return 2
    paths = write_views(args.task, args.seed, Path(args.out), args.init, args.height, args.width,
                        args.settle, args.ready)
    for p in paths:
        print(p)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``hato sim`` (with ``view``) to the hato command line."""
    sim = subparsers.add_parser("sim", help="simulation tools")
    sub = sim.add_subparsers(dest="sim_command", required=True)
    view = sub.add_parser("view", help="write PNG frames of the three cameras after a reset")
    view.add_argument("--task", default="block_stacking")
    view.add_argument("--seed", type=int, default=0)
    view.add_argument("--init", default="default", choices=("default", "rare"))
    view.add_argument("--out", default="sim_view")
    view.add_argument("--height", type=int, default=rig.CAMERA_HEIGHT)
    view.add_argument("--width", type=int, default=rig.CAMERA_WIDTH)
    view.add_argument("--settle", type=float, default=0.0,
                      help="simulated seconds to run (holding the reset pose) before rendering")
    view.add_argument("--ready", action="store_true",
                      help="first move the hands over the objects (wrist cameras look down)")
    view.set_defaults(func=_view)
