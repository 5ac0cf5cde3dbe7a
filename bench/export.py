"""LeRobot export throughput and size: `hato dataset export --format lerobot` on handover episodes.

Records slippery_handover episodes with ``hato collect`` (simulated rig, lockstep clock, cameras
at 240x320; ``--source synthetic`` writes synthetic bags instead, much faster but with flat
images), builds a hato dataset from them (10 Hz, every field) and times the export alone. Then
reads the export back with pyarrow and PyAV: colour PSNR against the dataset's frames (the worst
camera) and whether every depth frame is identical.

export_mb_per_s is hato dataset MB (10^6 bytes of its arrays) exported per second;
size_ratio_vs_bags is the export's size over the episode bags' size. Last line: one JSON object
with episodes, export_episodes_per_min, export_mb_per_s, size_ratio_vs_bags, image_psnr_db,
depth_exact.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # the simulated cameras render off-screen


def dir_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def make_bags(source: str, episodes: int, out: Path) -> list[Path]:
    """Episode bags of the handover task, recorded in simulation or synthetic."""
    if source == "collect":
        from hato.collect import collect

        collect("slippery_handover", episodes, out, keep="all")
        return sorted(p for p in (out / "bags").iterdir() if p.is_dir())
    from hato.data import synthetic
    from hato.data.typestore import get_typestore

    ts = get_typestore()
    paths = []
    for i in range(episodes):
        paths.append(out / "bags" / f"synthetic_{i:03d}")
        synthetic.write_episode(paths[-1], ts, synthetic.SynthSpec(
            duration_s=10.0, image_shape=(480, 640), offset=0.01 * i, seed=i))
    return paths


def check_export(data, out: Path) -> tuple[float, bool]:
    """Worst colour PSNR over the cameras, and whether every depth frame came back exactly."""
    import numpy as np
    import pyarrow.parquet as pq

    from hato.data.lerobot import features, video, writer

    table = pq.read_table(out / writer.DATA_FILE)
    psnr, exact = float("inf"), True
    for cam in data.cameras:
        if f"rgb_{cam}" in data.arrays:
            frames = video.read_video(out / writer.video_file(features.rgb_key(cam)))
            psnr = min(psnr, video.psnr_db(frames, np.asarray(data.arrays[f"rgb_{cam}"])))
        if f"depth_{cam}" in data.arrays:
            cells = table.column(features.depth_key(cam)).to_pylist()
            got = np.stack([video.decode_depth_png(c["bytes"]) for c in cells])
            exact &= bool(np.array_equal(got, data.arrays[f"depth_{cam}"]))
    return psnr, exact


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--source", choices=("collect", "synthetic"), default="collect")
    ap.add_argument("--video-codec", default="auto", choices=("auto", "av1", "h264"))
    args = ap.parse_args()
    from hato.data import dataset
    from hato.data.build import BuildConfig, build_dataset
    from hato.data.lerobot import ExportConfig, export_lerobot

    with tempfile.TemporaryDirectory(prefix="hato-bench-export-") as tmp:
        tmp = Path(tmp)
        bags = make_bags(args.source, args.episodes, tmp / "collect")
        bag_bytes = sum(dir_bytes(b) for b in bags)
        build_dataset(bags, tmp / "dataset", BuildConfig(), progress=False)
        data = dataset.load(tmp / "dataset")
        src_bytes = dir_bytes(tmp / "dataset" / "data")
        r = export_lerobot(tmp / "dataset", tmp / "lerobot",
                           ExportConfig(video_codec=args.video_codec))
        psnr, exact = check_export(data, tmp / "lerobot")
        n = len(data.episodes)
        print(f"{n} episodes ({args.source}), {r.frames} frames, {r.codec} video: export "
              f"{r.seconds:.1f} s, {r.bytes_written / 1e6:.1f} MB from {src_bytes / 1e6:.1f} MB "
              f"of dataset and {bag_bytes / 1e6:.1f} MB of bags")
        print(json.dumps({
            "episodes": n,
            "export_episodes_per_min": round(n / r.seconds * 60.0, 2),
            "export_mb_per_s": round(src_bytes / 1e6 / r.seconds, 2),
            "size_ratio_vs_bags": round(r.bytes_written / bag_bytes, 4),
            "image_psnr_db": round(psnr, 2),
            "depth_exact": exact,
        }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
