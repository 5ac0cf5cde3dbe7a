"""The episode bag writer: format, independent readers, metadata, drops, discard, disk full."""

from __future__ import annotations

import errno
import json
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.rosbag2 import Reader

from hato import rig, topics
from hato.data import bags
from hato.recording import EpisodeMetadata, EpisodeWriter, RecordedTopic, read_metadata

JS = "sensor_msgs/msg/JointState"
IMG = "sensor_msgs/msg/Image"
ARM = topics.arm_joint_states("left")
TOUCH = topics.hand_touch("right")
COLOR = topics.camera_color("head")
DEPTH = topics.camera_depth("head")
TOPICS = [RecordedTopic(ARM, JS), RecordedTopic(TOUCH, "hato_msgs/msg/TouchArray"),
          RecordedTopic(COLOR, IMG, "sensor"), RecordedTopic(DEPTH, IMG, "sensor")]


def _hdr(T, ns):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
        sec=ns // 10**9, nanosec=ns % 10**9), frame_id="")


def joint_cdr(ts, i: int) -> bytes:
    T = ts.types
    msg = T[JS](header=_hdr(T, i), name=rig.arm_joint_names("left"),
                position=np.full(6, float(i)), velocity=np.zeros(0), effort=np.zeros(0))
    return bytes(ts.serialize_cdr(msg, JS))


def touch_cdr(ts, i: int) -> bytes:
    T = ts.types
    msg = T["hato_msgs/msg/TouchArray"](header=_hdr(T, i), finger_names=list(rig.FINGERS),
                                        sensors_per_finger=6,
                                        values=np.full(30, i, dtype=np.uint16))
    return bytes(ts.serialize_cdr(msg, "hato_msgs/msg/TouchArray"))


def image_cdr(ts, arr: np.ndarray, enc: str) -> bytes:
    T = ts.types
    h, w = arr.shape[:2]
    msg = T[IMG](header=_hdr(T, 0), height=h, width=w, encoding=enc, is_bigendian=0,
                 step=arr.strides[0], data=np.frombuffer(arr.tobytes(), np.uint8))
    return bytes(ts.serialize_cdr(msg, IMG))


def _rgb(i: int) -> np.ndarray:
    y, x = np.mgrid[0:48, 0:64]
    return np.stack([(x * 4 + i) % 256, (y * 5) % 256, np.full_like(x, 100)], -1).astype(np.uint8)


def _depth(i: int) -> np.ndarray:
    y, x = np.mgrid[0:48, 0:64]
    return (500 + x * 10 + y + i).astype(np.uint16)


def write_some(ts, path: Path, n: int = 20, **opts) -> EpisodeMetadata:
    meta = EpisodeMetadata(name=path.name, task="slippery_handover", seed=7, operator="op")
    w = EpisodeWriter(path, TOPICS, meta, typestore=ts, **opts).open()
    t0 = 1_000_000_000
    for i in range(n):
        assert w.put(ARM, t0 + i * 10_000_000, joint_cdr(ts, i))
        assert w.put(TOUCH, t0 + i * 10_000_000 + 1, touch_cdr(ts, i))
        assert w.put(COLOR, t0 + i * 33_000_000, image_cdr(ts, _rgb(i), "rgb8"))
        assert w.put(DEPTH, t0 + i * 33_000_000 + 2, image_cdr(ts, _depth(i), "16UC1"))
    return w.close({"success_marked": True})


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_reads_back_with_rosbags(tmp_path, typestore, storage):
    path = tmp_path / "ep"
    meta = write_some(typestore, path, storage=storage)
    assert meta.complete and meta.total_drops == 0
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == storage
    by_name = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert by_name[TOUCH]["topic_metadata"]["type_description_hash"] == \
        typestore.hash_rihs01("hato_msgs/msg/TouchArray")
    assert by_name[COLOR]["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == \
        "reliable"
    stored = json.loads(info["custom_data"]["hato.episode"])
    assert stored["task"] == "slippery_handover" and stored["seed"] == 7

    with Reader(path) as r:
        got: dict[str, list] = {}
        for conn, stamp, raw in r.messages():
            got.setdefault(conn.topic, []).append((stamp, typestore.deserialize_cdr(
                raw, conn.msgtype)))
    assert [int(m.position[0]) for _, m in got[ARM]] == list(range(20))
    assert [s for s, _ in got[ARM]] == [1_000_000_000 + i * 10_000_000 for i in range(20)]
    assert [int(m.values[0]) for _, m in got[TOUCH]] == list(range(20))
    img = bags.decode_image(got[COLOR][5][1], IMG)
    np.testing.assert_array_equal(img, _rgb(5))
    np.testing.assert_array_equal(bags.decode_image(got[DEPTH][3][1], IMG), _depth(3))

    side = read_metadata(path)
    assert side.complete and side.success_marked is True and side.operator == "op"
    assert side.messages == {ARM: 20, TOUCH: 20, COLOR: 20, DEPTH: 20}
    assert bags.check_bag(path, typestore) == []


def test_mcap_reads_with_independent_readers(tmp_path, typestore):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = tmp_path / "ep"
    write_some(typestore, path)
    files = list(path.glob("*.mcap"))
    assert len(files) == 1
    with open(files[0], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == 80
        arm = []
        for schema, channel, _msg, decoded in reader.iter_decoded_messages():
            if channel.topic == ARM:
                assert schema.name == JS and schema.encoding == "ros2msg"
                arm.append(list(decoded.position))
            if channel.topic == DEPTH:
                assert decoded.encoding == "16UC1" and decoded.width == 64
    assert arm[4] == [4.0] * 6


def test_compressed_images(tmp_path, typestore):
    path = tmp_path / "ep"
    meta = write_some(typestore, path, compress_images="png")
    assert meta.complete
    with Reader(path) as r:
        names = {c.topic: c.msgtype for c in r.connections}
        assert names[f"{COLOR}/compressed"] == "sensor_msgs/msg/CompressedImage"
        assert COLOR not in names
        frames = {}
        for conn, _, raw in r.messages():
            if conn.msgtype.endswith("CompressedImage"):
                frames.setdefault(conn.topic, []).append(
                    bags.decode_image(typestore.deserialize_cdr(raw, conn.msgtype), conn.msgtype))
    np.testing.assert_array_equal(frames[f"{COLOR}/compressed"][7], _rgb(7))
    np.testing.assert_array_equal(frames[f"{DEPTH}/compressed"][7], _depth(7))
    assert read_metadata(path).messages[COLOR] == 20
    assert bags.check_bag(path, typestore) == []


def test_jpeg_colour_is_close_and_depth_lossless(tmp_path, typestore):
    path = tmp_path / "ep"
    write_some(typestore, path, n=3, compress_images="jpeg", jpeg_quality=95)
    with Reader(path) as r:
        for conn, _, raw in r.messages():
            msg = typestore.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == f"{COLOR}/compressed":
                assert "jpeg" in msg.format
                err = np.abs(bags.decode_image(msg, conn.msgtype).astype(int) - _rgb(0)).mean()
                assert err < 6
            if conn.topic == f"{DEPTH}/compressed":
                assert "png" in msg.format
    assert (path / "episode.json").is_file()


def test_slow_writer_counts_drops_per_topic(tmp_path, typestore, monkeypatch):
    path = tmp_path / "ep"
    meta = EpisodeMetadata(name="ep")
    w = EpisodeWriter(path, TOPICS, meta, typestore=typestore, queue_size=5)
    real = EpisodeWriter._store

    def slow(self, topic, stamp, data):
        time.sleep(0.02)
        real(self, topic, stamp, data)

    monkeypatch.setattr(EpisodeWriter, "_store", slow)
    w.open()
    accepted = sum(w.put(ARM, 1_000 + i, joint_cdr(typestore, i)) for i in range(100))
    meta = w.close()
    assert meta.complete
    assert 0 < meta.drops[ARM] == 100 - accepted
    assert meta.messages[ARM] == accepted
    assert meta.drops[TOUCH] == 0
    side = read_metadata(path)
    assert side.drops[ARM] == meta.drops[ARM]
    with Reader(path) as r:
        assert sum(1 for _ in r.messages()) == accepted
    info = bags.bag_info(path)
    assert info.metadata.total_drops == 100 - accepted
    assert f"drops:     {100 - accepted}" in bags.format_info(info)


def test_byte_bound_drops_large_messages(tmp_path, typestore, monkeypatch):
    w = EpisodeWriter(tmp_path / "ep", TOPICS, EpisodeMetadata(name="ep"), typestore=typestore,
                      queue_mb=1.0)
    monkeypatch.setattr(EpisodeWriter, "_store", lambda *a: time.sleep(0.05))
    w.open()
    big = image_cdr(typestore, np.zeros((240, 320, 3), np.uint8), "rgb8")  # 1 MiB holds ~4
    results = [w.put(COLOR, i, big) for i in range(30)]
    meta = w.close()
    assert not all(results) and meta.drops[COLOR] == results.count(False)


def test_discard_leaves_nothing(tmp_path, typestore):
    out = tmp_path / "episodes"
    out.mkdir()
    w = EpisodeWriter(out / "ep", TOPICS, EpisodeMetadata(name="ep"), typestore=typestore).open()
    for i in range(10):
        w.put(ARM, i, joint_cdr(typestore, i))
    w.discard()
    assert list(out.iterdir()) == []


def test_disk_full_marks_episode_incomplete(tmp_path, typestore, monkeypatch, caplog):
    real = EpisodeWriter._store
    calls = {"n": 0}

    def full(self, topic, stamp, data):
        calls["n"] += 1
        if calls["n"] > 5:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(self, topic, stamp, data)

    monkeypatch.setattr(EpisodeWriter, "_store", full)
    path = tmp_path / "ep"
    w = EpisodeWriter(path, TOPICS, EpisodeMetadata(name="ep"), typestore=typestore).open()
    for i in range(20):
        w.put(ARM, i, joint_cdr(typestore, i))
        time.sleep(0.001)
    meta = w.close()
    assert not meta.complete
    assert "disk full" in meta.error
    assert meta.messages[ARM] == 5 and meta.drops[ARM] == 15
    side = read_metadata(path)
    assert side is not None and not side.complete and "disk full" in side.error
    assert any("disk full" in p for p in bags.check_bag(path, typestore))


def test_bad_options_and_no_overwrite(tmp_path, typestore):
    meta = EpisodeMetadata(name="ep")
    with pytest.raises(ValueError, match="storage"):
        EpisodeWriter(tmp_path / "a", TOPICS, meta, typestore=typestore, storage="rosbag1")
    with pytest.raises(ValueError, match="compress_images"):
        EpisodeWriter(tmp_path / "a", TOPICS, meta, typestore=typestore, compress_images="gif")
    with pytest.raises(ValueError, match="not known"):
        EpisodeWriter(tmp_path / "a", [RecordedTopic("/x", "nope_msgs/msg/Nope")], meta,
                      typestore=typestore).open()
    assert not (tmp_path / "a").exists()
    (tmp_path / "b").mkdir()
    with pytest.raises(FileExistsError):
        EpisodeWriter(tmp_path / "b", TOPICS, meta, typestore=typestore).open()
    w = EpisodeWriter(tmp_path / "c", TOPICS, meta, typestore=typestore).open()
    with pytest.raises(KeyError, match="not recorded"):
        w.put("/not/recorded", 0, b"\x00\x01\x00\x00")
    w.discard()


def test_backlog_of_frames_drops_frames_before_state(tmp_path, typestore, monkeypatch):
    w = EpisodeWriter(tmp_path / "ep", TOPICS, EpisodeMetadata(name="ep"), typestore=typestore,
                      queue_mb=1.0)
    monkeypatch.setattr(EpisodeWriter, "_store", lambda *a: time.sleep(0.01))
    w.open()
    big = image_cdr(typestore, np.zeros((240, 320, 3), np.uint8), "rgb8")
    for i in range(40):
        w.put(COLOR, i, big)
        w.put(ARM, i, joint_cdr(typestore, i))
    meta = w.close()
    assert meta.drops[COLOR] > 20 and meta.drops[ARM] == 0 and meta.messages[ARM] == 40
