"""`hato dataset export --format lerobot`: a LeRobot v3.0 dataset that reads back (with plain
pyarrow and PyAV) to the same actions and low-dimensional observations bit for bit, the same
depth exactly and the same colour within the codec's error; lerobot-doctor finds no errors; bad
input and interrupted exports leave nothing that looks finished."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from hato import rig
from hato.data import build, dataset, synthetic
from hato.data import cli as data_cli
from hato.data.lerobot import ExportConfig, export_lerobot, features, video
from hato.data.lerobot import writer as lerobot_writer

CAMERAS = ("left_wrist", "head")
SIZE = (24, 32)


@pytest.fixture(scope="module")
def built(tmp_path_factory, typestore) -> Path:
    """Two short synthetic episodes built into a hato dataset (two cameras, small images)."""
    root = tmp_path_factory.mktemp("lerobot")
    bags = []
    for i, task in enumerate(("slippery_handover", "bottle_grasp")):
        spec = synthetic.SynthSpec(duration_s=1.6, image_shape=SIZE, cameras=CAMERAS,
                                   offset=0.1 * i, task=task, seed=i)
        bags.append(root / "bags" / f"ep{i}")
        synthetic.write_episode(bags[-1], typestore, spec)
    cfg = build.BuildConfig(image_size=SIZE, cameras=CAMERAS, engaged="all", test_fraction=0.0,
                            subsets=())
    build.build_dataset(bags, root / "dataset", cfg, progress=False)
    return root / "dataset"


@pytest.fixture(scope="module")
def exported(built, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("export") / "lerobot"
    report = export_lerobot(built, out, ExportConfig(progress=False))
    assert report.frames == dataset.load(built).meta["num_steps"] > 20
    return out


def _frames(root: Path) -> dict[str, np.ndarray]:
    """Every column of the data parquet, vectors stacked."""
    import pyarrow as pa

    table = pq.read_table(root / lerobot_writer.DATA_FILE)
    out: dict = {}
    for name in table.column_names:
        col = table.column(name).combine_chunks()
        if pa.types.is_fixed_size_list(col.type):
            out[name] = col.flatten().to_numpy().reshape(len(col), col.type.list_size)
        elif pa.types.is_struct(col.type):
            out[name] = col.to_pylist()
        else:
            out[name] = col.to_numpy()
    return out


def test_round_trip_is_exact_but_for_the_colour_codec(built, exported):
    src = dataset.load(built)
    a = src.arrays
    got = _frames(exported)
    info = json.loads((exported / "meta" / "info.json").read_text())
    ft = info["features"]
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10
    assert info["total_frames"] == src.meta["num_steps"] and info["total_episodes"] == 2
    expect = {"observation.state": np.concatenate([a["eef_pose"], a["hand_joints"]], axis=1),
              "observation.touch": a["touch"], "observation.arm_joints": a["arm_joints"],
              "action": a["action"], "timestamp_ns": a["timestamp_ns"],
              "episode_index": a["episode_index"]}
    for key, want in expect.items():
        assert got[key].dtype == np.dtype(ft[key]["dtype"]), key
        assert got[key].tobytes() == np.ascontiguousarray(want).astype(got[key].dtype).tobytes(), key
        if ft[key]["names"] is not None:
            assert len(ft[key]["names"]) == ft[key]["shape"][0] == want.shape[1], key
    assert ft["action"]["names"][:6] == rig.arm_joint_names("left")
    assert ft["action"]["names"][18:] == [f"{n}_norm" for n in rig.hand_joint_names("right")]
    assert ft["observation.touch"]["names"][30] == "right_index_0"
    assert np.array_equal(got["index"], np.arange(src.meta["num_steps"]))
    for e in range(2):
        sl = src.episode_slice(e)
        assert np.array_equal(got["frame_index"][sl], np.arange(sl.stop - sl.start))
        np.testing.assert_allclose(got["timestamp"][sl], np.arange(sl.stop - sl.start) / 10,
                                   atol=1e-6)
    for cam in CAMERAS:
        depth = np.stack([video.decode_depth_png(d["bytes"])
                          for d in got[features.depth_key(cam)]])
        assert depth.dtype == np.uint16 and np.array_equal(depth, a[f"depth_{cam}"])
        assert ft[features.depth_key(cam)]["dtype"] == "image"
        key = features.rgb_key(cam)
        assert ft[key]["dtype"] == "video" and ft[key]["shape"] == [*SIZE, 3]
        frames = video.read_video(exported / lerobot_writer.video_file(key))
        assert frames.shape == a[f"rgb_{cam}"].shape
        assert video.psnr_db(frames, a[f"rgb_{cam}"]) > video.MIN_PSNR_DB


def test_episodes_and_tasks_locate_each_episode(built, exported):
    src = dataset.load(built)
    eps = pq.read_table(exported / lerobot_writer.EPISODES_FILE).to_pylist()
    tasks = pq.read_table(exported / "meta" / "tasks.parquet")
    assert tasks.column("task").to_pylist() == ["slippery_handover", "bottle_grasp"]
    assert tasks.schema.pandas_metadata["index_columns"] == ["task"]
    got = _frames(exported)
    frames = video.read_video(exported / lerobot_writer.video_file(features.rgb_key("head")))
    for e, row in enumerate(eps):
        sl = src.episode_slice(e)
        assert (row["episode_index"], row["length"]) == (e, sl.stop - sl.start)
        assert (row["dataset_from_index"], row["dataset_to_index"]) == (sl.start, sl.stop)
        assert row["tasks"] == [src.episodes[e]["task"]]
        assert set(got["task_index"][sl]) == {e}
        first = round(row["videos/observation.images.head/from_timestamp"] * 10)
        last = round(row["videos/observation.images.head/to_timestamp"] * 10)
        assert (first, last) == (sl.start, sl.stop)
        # the synthetic frames are flat, each one's value names the camera message it came from
        assert np.abs(frames[first:last].mean(axis=(1, 2, 3))
                      - src.arrays["rgb_head"][sl].mean(axis=(1, 2, 3))).max() < 2.0
        assert row["stats/action/count"] == [sl.stop - sl.start]


def test_stats_are_those_of_every_frame(built, exported):
    a = dataset.load(built).arrays
    stats = json.loads((exported / "meta" / "stats.json").read_text())
    act = a["action"].astype(np.float64)
    s = stats["action"]
    assert set(s) == {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"}
    np.testing.assert_allclose(s["mean"], act.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(s["std"], act.std(axis=0), rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(s["min"], act.min(axis=0))
    np.testing.assert_array_equal(s["q50"], np.quantile(act, 0.5, axis=0, method="inverted_cdf"))
    assert s["count"] == [len(act)]
    rgb = a["rgb_head"].reshape(-1, 3).astype(np.float64) / 255.0
    img = stats["observation.images.head"]
    assert np.asarray(img["mean"]).shape == (3, 1, 1)
    np.testing.assert_allclose(np.ravel(img["mean"]), rgb.mean(axis=0), rtol=1e-9)
    np.testing.assert_allclose(np.ravel(img["std"]), rgb.std(axis=0), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.ravel(img["q90"]),
                               np.quantile(rgb, 0.9, axis=0, method="inverted_cdf"))
    d = a["depth_head"].astype(np.float64)
    dep = stats["observation.depth.head"]
    assert np.ravel(dep["max"]).tolist() == [d.max()]
    np.testing.assert_allclose(np.ravel(dep["mean"]), [d.mean()], rtol=1e-12)


def test_lerobot_doctor_finds_no_errors(exported):
    doctor = Path(sys.executable).with_name("lerobot-doctor")
    run = subprocess.run([str(doctor), "check", str(exported), "--json"], capture_output=True,
                         text=True, timeout=120)
    report = json.loads(run.stdout)
    assert (report["total_episodes"], report["format_version"]) == (2, "v3")
    failed = [(c["name"], m["message"]) for c in report["checks"] for m in c["messages"]
              if m["severity"] == "FAIL"]
    assert not failed and report["overall_severity"] != "FAIL", failed
    names = {c["name"] for c in report["checks"]}
    assert {"Video Integrity", "Metadata & Format Compliance"} <= names


def _cli(*argv: str) -> int:
    parser = argparse.ArgumentParser(prog="hato")
    data_cli.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(list(argv))
    return args.func(args)


def test_cli_exports_with_options_and_refuses_bad_input(built, tmp_path, capsys):
    out = tmp_path / "out"
    assert _cli("dataset", "export", "--format", "lerobot", "--dataset", str(built), "--out",
                str(out), "--video-codec", "h264", "--task-text", "hand the bottle over") == 0
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["features"]["observation.images.head"]["info"]["video.codec"] == "h264"
    assert pq.read_table(out / "meta" / "tasks.parquet").column("task").to_pylist() == [
        "hand the bottle over"]
    assert "README.md" in {p.name for p in out.iterdir()}
    assert "observation.touch" in (out / "README.md").read_text()
    with pytest.raises(SystemExit):
        _cli("dataset", "export", "--format", "rlds", "--dataset", str(built), "--out", "x")
    assert "invalid choice: 'rlds'" in capsys.readouterr().err
    with pytest.raises(FileNotFoundError, match="no_such_dataset"):
        _cli("dataset", "export", "--format", "lerobot", "--dataset",
             str(tmp_path / "no_such_dataset"), "--out", str(tmp_path / "o2"))
    with pytest.raises(FileNotFoundError, match="meta.json"):
        _cli("dataset", "export", "--format", "lerobot", "--dataset", str(tmp_path),
             "--out", str(tmp_path.parent / f"{tmp_path.name}-o3"))
    stamp = (out / "meta" / "info.json").stat().st_mtime_ns
    with pytest.raises(ValueError, match="not empty; pass --force"):
        _cli("dataset", "export", "--format", "lerobot", "--dataset", str(built), "--out",
             str(out))
    assert (out / "meta" / "info.json").stat().st_mtime_ns == stamp
    with pytest.raises(ValueError, match="--fps 30"):
        _cli("dataset", "export", "--format", "lerobot", "--dataset", str(built), "--out",
             str(tmp_path / "o4"), "--fps", "30")
    assert _cli("dataset", "export", "--format", "lerobot", "--dataset", str(built), "--out",
                str(out), "--force") == 0
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["features"]["observation.images.head"]["info"]["video.codec"] == (
        video.CODECS[video.choose_codec()][1])
    assert pq.read_table(out / "meta" / "tasks.parquet").num_rows == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.parametrize("force", [False, True])
def test_an_interrupted_export_leaves_no_dataset(built, tmp_path, monkeypatch, force):
    out = tmp_path / "out"
    if force:
        out.mkdir()
        (out / "keep.txt").write_text("previous export")
    calls = {"n": 0}
    real = lerobot_writer._write_episode

    def dies_on_second_episode(*args, **kw):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(*args, **kw)

    monkeypatch.setattr(lerobot_writer, "_write_episode", dies_on_second_episode)
    with pytest.raises(KeyboardInterrupt):
        export_lerobot(built, out, ExportConfig(progress=False, force=force))
    assert calls["n"] == 2
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == (["out"] if force else [])
    if force:
        assert [p.name for p in out.iterdir()] == ["keep.txt"]
