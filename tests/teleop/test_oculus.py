"""oculus_reader stream parsing and the adb source, on realistic logcat lines."""

from __future__ import annotations

import io
import threading
from types import SimpleNamespace

import numpy as np
import pytest
from hato_teleop.oculus import AdbSource, LineParser, ParseError, parse_buttons, parse_payload

from hato_teleop import oculus

R_POSE = "0.99 0.0 0.141 0.12 0.0 1.0 0.0 -0.35 -0.141 0.0 0.99 -0.25 0 0 0 1"
L_POSE = "1 0 0 -0.2 0 1 0 -0.3 0 0 1 -0.28 0 0 0 1"
BUTTONS = ("R,A,RTr,RThU,rightJS 0.25 -0.5,rightGrip 0.75,rightTrig 0.875,"
           "L,Y,LJ,leftJS -1.0 0.0,leftGrip 0.0,leftTrig 0.1")


def logcat(payload: str, tag: str = "wE9ryARX") -> str:
    return f"12-13 12:00:01.234  4242  4301 I {tag}: {payload}\n"


def good_line() -> str:
    return logcat(f"r:{R_POSE}|l:{L_POSE}&{BUTTONS}")


def test_full_line_gives_both_poses_and_inputs():
    p = LineParser()
    f = p.feed(good_line())
    assert f is not None and set(f.controllers) == {"left", "right"}
    r, ll = f.controllers["right"], f.controllers["left"]
    assert r.pose.shape == (4, 4)
    assert r.pose[0, 3] == pytest.approx(0.12) and r.pose[2, 0] == pytest.approx(-0.141)
    assert ll.pose[:3, 3] == pytest.approx([-0.2, -0.3, -0.28])
    assert r.trigger == pytest.approx(0.875) and r.grip == pytest.approx(0.75)
    assert r.thumbstick == pytest.approx((0.25, -0.5))
    assert r.primary_button and not r.secondary_button
    assert r.trigger_pressed and r.thumb_rest_touched and not r.grip_pressed
    assert not r.thumbstick_pressed
    assert ll.secondary_button and ll.thumbstick_pressed and not ll.primary_button
    assert ll.trigger == pytest.approx(0.1) and ll.thumbstick == pytest.approx((-1.0, 0.0))
    assert p.stats.frames == 1 and p.stats.malformed == 0


def test_other_apps_lines_are_ignored_not_counted_as_malformed():
    p = LineParser()
    assert p.feed("12-13 12:00:01.000  100  200 D ActivityManager: resumed\n") is None
    assert p.feed(b"--------- beginning of main\n") is None
    assert p.stats.malformed == 0 and p.stats.lines == 2


@pytest.mark.parametrize("bad", [
    logcat(f"r:{R_POSE}|l:{L_POSE}"),  # no buttons
    logcat(f"r:{R_POSE[:30]}&{BUTTONS}"),  # line cut mid-transform
    logcat(f"r:{R_POSE} 0.5|l:{L_POSE}&{BUTTONS}"),  # 17 values
    logcat(f"r:{R_POSE.replace('0.12', 'nan')}&{BUTTONS}"),  # NaN
    logcat(f"r:{R_POSE.replace('0.12', 'x.1')}&{BUTTONS}"),  # not a number
    logcat(f"r:{R_POSE.replace('0 0 0 1', '0 0 1 1')}&{BUTTONS}"),  # bad last row
    logcat(f"r:2 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1&{BUTTONS}"),  # scaled, not a rotation
    logcat(f"q:{R_POSE}&{BUTTONS}"),  # unknown controller key
    logcat(f"r:{R_POSE}|r:{R_POSE}&{BUTTONS}"),  # twice the same controller
    logcat(f"&{BUTTONS}"),  # no transform at all
    logcat(f"r:{R_POSE}&R,rightTrig"),  # analog without value
    logcat(f"r:{R_POSE}&R,rightJS 0.1"),  # stick with one value
    logcat(f"r:{R_POSE}&R,Banana"),  # unknown button
    logcat(f"r:{R_POSE}&R,rightTrig inf"),
    logcat(f"r:{R_POSE}&R&L"),
    "12-13 12:00:01.234  4242  4301 I wE9ryARX\n",  # tag without payload
    b"12-13 I wE9ryARX: r:\xff\xfe\x00&R\n",  # binary garbage
])
def test_broken_lines_are_counted_and_skipped(bad):
    p = LineParser()
    assert p.feed(bad) is None
    assert p.stats.malformed == 1 and p.stats.frames == 0 and p.stats.last_error
    # The parser keeps working after a bad line.
    assert p.feed(good_line()) is not None and p.stats.frames == 1


def test_only_one_controller_tracked():
    f = parse_payload(f"r:{R_POSE}|&R,rightTrig 0.6")
    assert set(f.controllers) == {"right"}
    assert f.controllers["right"].trigger == pytest.approx(0.6)
    # Analog values missing from the text default to released.
    f = parse_payload(f"l:{L_POSE}&L,LTr")
    c = f.controllers["left"]
    assert c.trigger == 0.0 and c.grip == 0.0 and c.thumbstick == (0.0, 0.0) and c.trigger_pressed


def test_out_of_range_analog_values_are_clipped():
    f = parse_payload(f"r:{R_POSE}&R,rightTrig 1.3,rightGrip -0.2,rightJS 1.5 -2")
    c = f.controllers["right"]
    assert c.trigger == 1.0 and c.grip == 0.0 and c.thumbstick == (1.0, -1.0)


def test_parse_buttons_names():
    b = parse_buttons("R,A,B,RTr,RG,RThU,RJ,L,X,Y,LTr,LG,LThU,LJ,rightTrig 0.5,leftGrip 0.25,"
                      "rightJS 0 1,leftJS -1 0")
    for name in oculus.RIGHT_BUTTONS + oculus.LEFT_BUTTONS:
        assert b[name] is True
    assert b["rightTrig"] == (0.5,) and b["leftGrip"] == (0.25,)
    assert b["rightJS"] == (0.0, 1.0) and b["leftJS"] == (-1.0, 0.0)
    none = parse_buttons("R,L")
    assert not any(none[n] for n in oculus.RIGHT_BUTTONS + oculus.LEFT_BUTTONS)
    with pytest.raises(ParseError):
        parse_buttons("R,rightGrip 0.1 0.2")


def test_format_payload_round_trip():
    f = parse_payload(f"r:{R_POSE}|l:{L_POSE}&{BUTTONS}")
    g = parse_payload(oculus.format_payload(f))
    for side in ("left", "right"):
        a, b = f.controllers[side], g.controllers[side]
        np.testing.assert_allclose(a.pose, b.pose, atol=1e-6)
        assert (a.trigger, a.grip) == pytest.approx((b.trigger, b.grip), abs=1e-4)
        assert a.primary_button == b.primary_button and a.secondary_button == b.secondary_button
        assert a.thumbstick_pressed == b.thumbstick_pressed


# --- adb source with a fake process -------------------------------------------------------------

class FakeProc:
    """Stands in for `adb logcat`: yields canned lines, then ends (a lost device)."""

    def __init__(self, lines: list[bytes]):
        self.stdout = io.BytesIO(b"".join(lines))
        self.returncode: int | None = None

    def poll(self):
        return self.returncode

    def terminate(self):
        self.returncode = -15

    def wait(self, timeout=None):
        self.returncode = 0 if self.returncode is None else self.returncode
        return self.returncode


def test_adb_source_reads_frames_survives_garbage_and_reconnects():
    cmds: list[list[str]] = []
    batches = [
        [good_line().encode(), b"garbage wE9ryARX: r:1 2 3&\n", good_line().encode()],
        [good_line().encode()],
    ]

    def popen(cmd):
        cmds.append(cmd)
        return FakeProc(batches[len(cmds) - 1] if len(cmds) <= len(batches) else [])

    frames, status = [], []
    got3 = threading.Event()

    def on_frame(f):
        frames.append(f)
        if len(frames) >= 3:
            got3.set()

    src = AdbSource(on_frame, device="192.168.1.20:5555", retry_s=0.01,
                    on_status=status.append, popen=popen)
    src.start()
    assert got3.wait(10.0)
    src.stop()
    assert len(frames) >= 3
    assert src.parser.stats.malformed == 1
    assert src.connects >= 2 and src.losses >= 1
    assert cmds[0] == ["adb", "-s", "192.168.1.20:5555", "logcat", "-T", "0"]
    assert any("lost" in s for s in status)
    assert all(f.stamp_ns > 0 for f in frames)


class RawPipe(io.RawIOBase):
    """An unbuffered pipe (what ``Popen(bufsize=0).stdout`` is), counting its reads."""

    def __init__(self, data: bytes, most: int = 1 << 20):
        self.data, self.pos, self.reads, self.most = data, 0, 0, most

    def readable(self):
        return True

    def readinto(self, b):
        self.reads += 1
        n = min(len(b), len(self.data) - self.pos, self.most)
        b[:n] = self.data[self.pos:self.pos + n]
        self.pos += n
        return n


def test_adb_source_reads_in_chunks_and_drops_overlong_lines():
    huge = b"x" * 1_000_000 + b" wE9ryARX: not a frame\n"
    pipe = RawPipe(good_line().encode() + huge + good_line().encode() * 2)
    frames, status = [], []
    src = AdbSource(frames.append, popen=lambda cmd: SimpleNamespace(
        stdout=pipe, poll=lambda: 0, terminate=lambda: None, wait=lambda timeout=None: 0),
        on_status=status.append)
    src.run_once()
    assert len(frames) == 3  # the frames around the 1 MB line all arrive
    assert src.parser.stats.overlong == 1 and src.parser.stats.malformed == 0
    assert any("longer than" in s for s in status)
    assert pipe.reads < 100  # chunks, not one system call per byte


def test_iter_lines_splits_across_chunks_and_keeps_a_last_unterminated_line():
    pipe = RawPipe(b"ab\ncd" + b"e" * 10 + b"\n\nxyz", most=3)
    dropped = []
    lines = list(oculus.iter_lines(pipe, max_line=8, on_overlong=lambda: dropped.append(1)))
    assert lines == [b"ab\n", b"\n", b"xyz"] and dropped == [1]


def test_missing_adb_is_a_clear_error():
    with pytest.raises(oculus.AdbMissingError, match="adb"):
        AdbSource(lambda f: None, adb="adb-that-does-not-exist-here")


def test_adb_command_usb_default():
    assert oculus.adb_command() == ["adb", "logcat", "-T", "0"]
    assert oculus.adb_command("adb", "1WMHH000000") == ["adb", "-s", "1WMHH000000", "logcat",
                                                        "-T", "0"]
