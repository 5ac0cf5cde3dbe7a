"""The bag -> dataset pipeline: resampling alignment, engaged steps, fields, bad bags."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hato import rig, topics
from hato.data import build, dataset, synthetic
from hato.data.resample import latest_at_or_before, make_ticks, quat_to_rotvec, rotvec_to_quat

SMALL = dict(image_size=(24, 32))


def _cfg(**kw) -> build.BuildConfig:
    return build.BuildConfig(**{**SMALL, **kw})


def test_latest_at_or_before_never_looks_ahead():
    stamps = np.array([10, 20, 20, 35])
    ticks = np.array([5, 10, 19, 20, 34, 35, 100])
    assert latest_at_or_before(stamps, ticks).tolist() == [-1, 0, 0, 2, 2, 3, 3]
    with pytest.raises(ValueError, match="sorted"):
        latest_at_or_before(np.array([3, 1]), ticks)
    t = make_ticks(1_000, 1_000 + 10**9, 10.0)
    assert t.size == 11 and np.all(np.diff(t) == 100_000_000)
    with pytest.raises(ValueError):
        make_ticks(0, 1, 0.0)


def test_quaternion_to_axis_angle():
    rng = np.random.default_rng(1)
    r = rng.normal(size=(50, 3))
    r *= (rng.uniform(0, np.pi - 1e-3, 50) / np.linalg.norm(r, axis=1))[:, None]
    q = rotvec_to_quat(r)
    np.testing.assert_allclose(quat_to_rotvec(q), r, atol=1e-9)
    np.testing.assert_allclose(quat_to_rotvec(-q), r, atol=1e-9)  # double cover
    np.testing.assert_allclose(quat_to_rotvec(np.array([0, 0, 0, 1.0])), 0, atol=1e-12)
    with pytest.raises(ValueError):
        quat_to_rotvec(np.zeros(4))


def test_steps_take_latest_message_at_or_before_each_tick(make_episode, typestore):
    spec = dict(duration_s=2.0)
    bag = make_episode(**spec)
    s = synthetic.SynthSpec(**spec)
    res = build.extract_episode(bag, _cfg(engaged="all"), typestore)
    ticks = res.arrays["timestamp_ns"]
    assert res.steps_kept == ticks.size > 15
    assert np.all(np.diff(ticks) == 100_000_000)  # one 10 Hz clock

    def expected(topic, rate):
        return latest_at_or_before(synthetic.message_times(s, topic, rate), ticks)

    k = expected(topics.arm_joint_states("right"), s.state_hz)
    np.testing.assert_allclose(res.arrays["arm_joints"][:, 6:],
                               np.stack([synthetic.arm_value(i, s) for i in k]), atol=1e-6)
    k = expected(topics.hand_joint_states("left"), s.state_hz)
    np.testing.assert_allclose(res.arrays["hand_joints"][:, :6],
                               np.stack([synthetic.hand_value_deg(i) for i in k]), atol=1e-4)
    k = expected(topics.hand_touch("right"), s.state_hz)
    np.testing.assert_array_equal(res.arrays["touch"][:, 30:], np.repeat(k[:, None], 30, 1))
    k = expected(topics.arm_eef_pose("left"), s.state_hz)
    np.testing.assert_allclose(res.arrays["eef_pose"][:, 0], k * 1e-3, atol=1e-6)
    np.testing.assert_allclose(res.arrays["eef_pose"][:, 5], k * 1e-2, atol=1e-5)  # rz
    k = expected(topics.camera_color("head"), s.camera_hz)
    assert res.arrays["rgb_head"].shape == (ticks.size, 24, 32, 3)
    np.testing.assert_array_equal(res.arrays["rgb_head"][:, 3, 4, 0], k % 256)
    k = expected(topics.camera_depth("left_wrist"), s.camera_hz)
    assert res.arrays["depth_left_wrist"].dtype == np.uint16
    np.testing.assert_array_equal(res.arrays["depth_left_wrist"][:, 0, 0], 1000 + 3 * k)
    # Action: arm joint targets in rad, hand targets normalised 0..1.
    sl = rig.action_slices()
    k = expected(topics.arm_joint_command("right"), s.command_hz)
    t_s = (synthetic.message_times(s, topics.arm_joint_command("right"), s.command_hz)[k]
           - s.start_ns) * 1e-9
    np.testing.assert_allclose(res.arrays["action"][:, sl["right_arm"]],
                               np.stack([synthetic.command_value(i, s, t)
                                         for i, t in zip(k, t_s, strict=True)]), atol=1e-6)
    np.testing.assert_allclose(res.arrays["action"][:, sl["left_hand"]],
                               np.broadcast_to(55.0 / rig.HAND_UPPER_DEG, (ticks.size, 6)),
                               atol=1e-6)


def test_only_engaged_steps_are_kept(make_episode, typestore):
    # Commands never change (frozen from t=0): only the trigger window counts.
    bag = make_episode(duration_s=3.0, engaged=(1.0, 2.0), command_freeze_s=0.0)
    res = build.extract_episode(bag, _cfg(), typestore)
    t = (res.arrays["timestamp_ns"] - synthetic.SynthSpec().start_ns) * 1e-9
    assert res.steps_kept > 0 and res.steps_kept < res.steps_total
    # The quest input arrives at 60 Hz with up to 30% jitter: allow one message of lag.
    assert t.min() >= 1.0 and t.max() <= 2.0 + 1 / 60 * 1.3
    assert res.steps_kept >= 9
    # Trigger never held, commands change until 1.5 s: "command" keeps only t < ~1.5.
    bag = make_episode(duration_s=3.0, engaged=(10.0, 11.0), command_freeze_s=1.5)
    res = build.extract_episode(bag, _cfg(), typestore)
    t = (res.arrays["timestamp_ns"] - synthetic.SynthSpec().start_ns) * 1e-9
    assert res.steps_kept > 5 and t.max() <= 1.5 + 0.1 + 0.03
    res_trig = None
    with pytest.raises(Exception, match="no"):
        res_trig = build.build_dataset([bag], bag.parent.parent / "ds_trig",
                                       _cfg(engaged="trigger"), typestore=typestore,
                                       progress=False, report=lambda s: None)
    assert res_trig is None


def test_late_camera_drops_leading_steps(make_episode, typestore):
    bag = make_episode(duration_s=2.0, delays={topics.camera_color("head"): 1.0})
    res = build.extract_episode(bag, _cfg(), typestore)
    t = (res.arrays["timestamp_ns"] - synthetic.SynthSpec().start_ns) * 1e-9
    assert t.min() >= 1.0
    assert res.steps_total - res.steps_kept >= 9


def test_compressed_and_sqlite_bags_give_the_same_steps(make_episode, typestore):
    a = build.extract_episode(make_episode(duration_s=1.0), _cfg(), typestore)
    b = build.extract_episode(make_episode(duration_s=1.0, compressed=True, storage="sqlite3"),
                              _cfg(), typestore)
    assert a.arrays.keys() == b.arrays.keys()
    for k in a.arrays:
        np.testing.assert_array_equal(a.arrays[k], b.arrays[k], err_msg=k)


def test_fields_cameras_and_resolution_are_options(make_episode, typestore, tmp_path):
    bag = make_episode(duration_s=1.0)
    cfg = _cfg(cameras=("head",), fields=("eef_pose", "touch", "rgb"), image_size=(12, 16))
    report = build.build_dataset([bag], tmp_path / "ds", cfg, typestore=typestore,
                                 progress=False)
    data = dataset.load(report.out)
    assert set(data.arrays) == {"eef_pose", "touch", "rgb_head", "action", "timestamp_ns",
                                "episode_index"}
    assert data.arrays["rgb_head"].shape[1:] == (12, 16, 3)
    # the size the images were recorded at is kept: a deployment renders or captures at it
    h, w = synthetic.SynthSpec().image_shape
    assert data.meta["episodes"][0]["source_image_size"] == {"head": [h, w]}
    with pytest.raises(ValueError, match="unknown cameras"):
        build.BuildConfig(cameras=("belly",)).validate()
    with pytest.raises(ValueError, match="unknown fields"):
        build.BuildConfig(fields=("smell",)).validate()
    with pytest.raises(ValueError, match="rate_hz"):
        build.BuildConfig(rate_hz=float("nan")).validate()


def test_corrupt_truncated_and_incomplete_bags_are_skipped_by_name(make_episode, typestore,
                                                                   tmp_path):
    good = [make_episode(duration_s=1.0, offset=i) for i in range(3)]
    truncated = make_episode("truncated", duration_s=1.0)
    f = next(truncated.glob("*.mcap"))
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    garbage = make_episode("garbage", duration_s=1.0)
    next(garbage.glob("*.mcap")).write_bytes(b"\x89MCAP0\r\nnot really")
    incomplete = make_episode("incomplete", duration_s=1.0)
    side = json.loads((incomplete / "episode.json").read_text())
    side["complete"] = False
    (incomplete / "episode.json").write_text(json.dumps(side))
    said: list[str] = []
    report = build.build_dataset([tmp_path / "bags"], tmp_path / "ds", _cfg(),
                                 typestore=typestore, progress=False, report=said.append)
    assert report.episodes == 3
    skipped = {s["bag"] for s in report.skipped}
    assert skipped == {str(truncated), str(garbage), str(incomplete)}
    assert all(any(name in line for line in said) for name in ("truncated", "garbage",
                                                                "incomplete"))
    data = dataset.load(report.out)
    assert sorted(e["bag"] for e in data.episodes) == sorted(str(g) for g in good)
    assert len(data.meta["skipped"]) == 3
    # Nothing of the skipped bags was used: every step belongs to a good episode.
    assert data.arrays["episode_index"].max() == 2
    # An incomplete (e.g. repaired) episode can be included on request.
    report = build.build_dataset([incomplete], tmp_path / "ds2",
                                 _cfg(include_incomplete=True), typestore=typestore,
                                 progress=False)
    assert report.episodes == 1


def test_existing_output_is_not_overwritten(make_episode, typestore, tmp_path):
    bag = make_episode(duration_s=1.0)
    out = tmp_path / "ds"
    out.mkdir()
    (out / "precious").write_text("x")
    with pytest.raises(FileExistsError):
        build.build_dataset([bag], out, _cfg(), typestore=typestore, progress=False)
    assert (out / "precious").exists()
    build.build_dataset([bag], out, _cfg(), typestore=typestore, progress=False, overwrite=True)
    assert not (out / "precious").exists() and (out / "meta.json").exists()


def test_missing_camera_is_named(make_episode, typestore):
    bag = make_episode(duration_s=1.0, cameras=("head",))
    with pytest.raises(Exception, match="left_wrist"):
        build.extract_episode(bag, _cfg(), typestore)
    res = build.extract_episode(bag, _cfg(cameras=("head",)), typestore)
    assert res.steps_kept > 5 and "rgb_left_wrist" not in res.arrays


def test_malformed_messages_are_named_and_skipped(make_episode, typestore, tmp_path):
    import shutil

    from rosbags.rosbag2 import Reader, Writer

    src = make_episode(duration_s=1.0)
    dst = tmp_path / "bags" / "malformed"
    with Reader(src) as r, Writer(dst, version=9) as w:
        conns = {c.id: w.add_connection(c.topic, c.msgtype, typestore=typestore)
                 for c in r.connections}
        for k, (c, stamp, raw) in enumerate(r.messages()):
            if c.topic == topics.arm_joint_states("left") and k > 50:
                raw = raw[:10]
            w.write(conns[c.id], stamp, raw)
    shutil.copy(src / "episode.json", dst / "episode.json")
    said: list[str] = []
    report = build.build_dataset([src, dst], tmp_path / "ds", _cfg(), typestore=typestore,
                                 progress=False, report=said.append)
    # the bag is kept; its undecodable messages are named and skipped, and the steps after
    # them, where the left arm's state would be stale, are dropped
    assert report.episodes == 2 and report.skipped == []
    bad = [u for u in report.undecodable if u["bag"] == str(dst)]
    assert bad and {u["topic"] for u in bad} == {topics.arm_joint_states("left")}
    assert any("malformed" in line and "do not decode" in line for line in said)
    data = dataset.load(tmp_path / "ds")
    lengths = {Path(e["bag"]).name: e["length"] for e in data.episodes}
    assert 0 < lengths["malformed"] < lengths[src.name]
