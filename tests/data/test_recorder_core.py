"""The recorder core: button edges, commands, metadata from the task status, discard."""

from __future__ import annotations

import numpy as np
import pytest

from hato import rig, topics
from hato.data import bags
from hato.recording import RecordedTopic, read_metadata
from hato.recording.recorder import Recorder, parse_button_map, parse_command

ARM = topics.arm_joint_states("left")


def joint_cdr(ts, i: int) -> bytes:
    T = ts.types
    msg = T["sensor_msgs/msg/JointState"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=i),
                                        frame_id=""),
        name=rig.arm_joint_names("left"), position=np.full(6, float(i)), velocity=np.zeros(0),
        effort=np.zeros(0))
    return bytes(ts.serialize_cdr(msg, "sensor_msgs/msg/JointState"))

REC = [RecordedTopic(ARM, "sensor_msgs/msg/JointState"),
       RecordedTopic(topics.SIM_TASK_STATUS, "hato_msgs/msg/TaskStatus", "latched")]


@pytest.fixture
def rec(tmp_path, typestore):
    clock = {"t": 1_700_000_000_000_000_000}

    def now():
        clock["t"] += 1_000_000
        return clock["t"]

    return Recorder(tmp_path / "episodes", REC, {"flush_interval_s": 0.2}, operator="ann",
                    clock_ns=now, typestore=typestore)


def _press(rec, side, button, times=1):
    for _ in range(times):
        rec.on_controller(side, {button: True})


def _release(rec, side, button):
    rec.on_controller(side, {button: False})


def test_buttons_are_edge_triggered(rec, typestore):
    _press(rec, "right", "primary", times=5)  # held: one start, not five toggles
    assert rec.recording
    for i in range(10):
        rec.on_message(ARM, joint_cdr(typestore, i))
    _press(rec, "left", "primary")  # not bound
    assert rec.recording
    _release(rec, "right", "primary")
    _press(rec, "right", "primary")  # second press stops
    assert not rec.recording
    st = rec.status()
    assert st["episodes_saved"] == 1 and st["messages"] == 10 and st["drops"] == 0
    path = st["path"]
    meta = read_metadata(path)
    assert meta.complete and meta.operator == "ann" and meta.messages[ARM] == 10
    assert bags.check_bag(path, typestore) == []


def test_discard_button_removes_the_episode(rec, typestore, tmp_path):
    _press(rec, "right", "primary")
    rec.on_message(ARM, joint_cdr(typestore, 0))
    _press(rec, "right", "secondary")
    assert not rec.recording
    assert rec.status()["episodes_discarded"] == 1
    assert list((tmp_path / "episodes").iterdir()) == []
    _release(rec, "right", "secondary")
    _press(rec, "right", "secondary")  # discard when idle: ignored
    assert rec.status()["episodes_discarded"] == 1


def test_commands_and_task_metadata(rec, typestore):
    rec.on_task_status({"task": "slippery_handover", "seed": 42, "init": "rare", "episode": 3,
                        "pickup": False, "success": False})
    rec.on_command('start {"note": "first try"}')
    assert rec.recording
    rec.on_message(ARM, joint_cdr(typestore, 0))
    rec.on_task_status({"task": "slippery_handover", "seed": 42, "init": "rare", "episode": 3,
                        "pickup": True, "success": True})
    rec.on_task_status({"task": "slippery_handover", "seed": 42, "init": "rare", "episode": 3,
                        "pickup": True, "success": False})  # success seen once counts
    rec.on_command('{"command": "stop", "success": false}')
    meta = read_metadata(rec.status()["path"])
    assert meta.task == "slippery_handover" and meta.seed == 42 and meta.init == "rare"
    assert meta.success_detected is True and meta.pickup_detected is True
    assert meta.success_marked is False and meta.success is False  # the operator's mark wins
    assert meta.extra["note"] == "first try" and meta.extra["sim_episode"] == 3
    assert meta.name.startswith("slippery_handover_")


def test_bad_commands_and_mappings_are_named():
    with pytest.raises(ValueError, match="unknown recorder command"):
        parse_command("explode")
    with pytest.raises(ValueError, match="JSON"):
        parse_command("stop {bad json")
    assert parse_command("stop") == ("stop", {})
    assert parse_command('stop {"success": true}') == ("stop", {"success": True})
    with pytest.raises(ValueError, match="unknown button"):
        parse_button_map("start_stop:right.turbo")
    with pytest.raises(ValueError, match="two actions"):
        parse_button_map("start:right.primary,discard:right.primary")
    assert parse_button_map("") == []
    b = parse_button_map("start:left.primary, stop:left.secondary")
    assert [(x.side, x.button, x.action) for x in b] == [("left", "primary", "start"),
                                                        ("left", "secondary", "stop")]


def test_shutdown_saves_the_open_episode(rec, typestore):
    rec.start()
    rec.on_message(ARM, joint_cdr(typestore, 0))
    rec.close()
    meta = read_metadata(rec.status()["path"])
    assert meta.complete and meta.extra["ended_by"] == "shutdown"


def test_start_failure_is_reported_not_raised(tmp_path, typestore):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    r = Recorder(blocker / "sub", REC, typestore=typestore)
    assert not r.start()
    assert "could not start episode" in r.status()["last_error"]
    assert not r.recording


def test_task_status_arriving_after_start_still_names_the_episode(rec, typestore):
    rec.start()
    rec.on_task_status({"task": "tower_block_stacking", "seed": 5, "init": "rare",
                        "episode": 0, "pickup": False, "success": False})
    meta = rec.stop()
    assert meta.task == "tower_block_stacking" and meta.seed == 5 and meta.init == "rare"
    assert meta.success_detected is False


def test_background_close_reports_idle_at_once(tmp_path, typestore, monkeypatch):
    import time

    from hato.recording import EpisodeWriter

    real = EpisodeWriter._store
    monkeypatch.setattr(EpisodeWriter, "_store",
                        lambda self, *a: (time.sleep(0.01), real(self, *a)))
    changes = []
    r = Recorder(tmp_path / "episodes", REC, typestore=typestore, background_close=True,
                 on_change=lambda: changes.append(r.status()))
    r.start()
    for i in range(100):  # ~1 s of backlog for the slow writer
        r.on_message(ARM, joint_cdr(typestore, i))
    t0 = time.monotonic()
    assert r.stop() is None
    assert time.monotonic() - t0 < 0.3 and not r.recording
    assert changes[-1]["episodes_saved"] == 0 and changes[-1]["path"]
    r.start()  # a new episode may begin while the last one is still being written
    r.close()
    assert r.status()["episodes_saved"] == 2
    metas = [read_metadata(p) for p in sorted((tmp_path / "episodes").iterdir())]
    assert sorted(m.messages[ARM] for m in metas) == [0, 100]
    assert all(m.complete for m in metas)
