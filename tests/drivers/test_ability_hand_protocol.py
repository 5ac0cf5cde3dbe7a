"""Ability Hand wire format, checked against bytes worked out by hand from the protocol."""

from __future__ import annotations

import numpy as np
import pytest
from hato_drivers.ability_hand import protocol as p

from hato import rig


def test_position_command_bytes_match_hand_computed_frame():
    # hardware degrees: index 30, thumb rotator -60 (the hardware reads the rotator negative)
    frame = p.encode_position_command([30.0, 0, 0, 0, 0, -60.0], address=0x50, reply_variant=1)
    # 30 deg * 32767 / 150 = 6553.4 -> 6553 = 0x1999 (LE 99 19)
    # -60 deg -> -13106.8 -> -13107 = 0xCCCD (LE CD CC)
    # byte sum 0x50+0x10+0x99+0x19+0xCD+0xCC = 683 = 0x2AB -> checksum (-0xAB) & 0xFF = 0x55
    expected = bytes.fromhex("5010 9919 0000 0000 0000 0000 CDCC 55")
    assert frame == expected
    assert sum(frame) % 256 == 0


@pytest.mark.parametrize("variant, mode", [(1, 0x10), (2, 0x11), (3, 0x12)])
def test_mode_byte_selects_reply_variant(variant, mode):
    frame = p.encode_position_command(np.zeros(6), reply_variant=variant)
    assert frame[1] == mode
    assert len(frame) == p.COMMAND_LENGTH == 15
    # all-zero positions: checksum is -(0x50 + mode)
    assert frame[-1] == (-(0x50 + mode)) & 0xFF


def test_command_saturates_at_protocol_full_scale_and_rejects_bad_input():
    frame = p.encode_position_command([200.0, -200.0, 150.0, 0, 0, 0])
    assert frame[2:8] == bytes.fromhex("FF7F 0180 FF7F")  # +32767, -32767, +32767
    with pytest.raises(ValueError, match="non-finite"):
        p.encode_position_command([np.nan, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="6 joint angles"):
        p.encode_position_command([0.0] * 5)
    with pytest.raises(ValueError, match="reply_variant"):
        p.encode_position_command(np.zeros(6), reply_variant=4)
    with pytest.raises(ValueError, match="address"):
        p.encode_position_command(np.zeros(6), address=300)


def test_command_decodes_back_within_one_count():
    deg_hw = np.array([5.0, 42.5, 110.0, 77.7, 90.0, -120.0])
    cmd = p.decode_position_command(p.encode_position_command(deg_hw, 0x51, 2))
    assert cmd.address == 0x51 and cmd.reply_variant == 2
    np.testing.assert_allclose(cmd.deg_hw, deg_hw, atol=150 / 32767)


def test_touch_unpacking_of_one_hand_computed_group():
    # v0 = 0x123, v1 = 0x456 -> 23, (0x1 | 0x6 << 4) = 61, 45
    data = bytes.fromhex("236145") + bytes(42)
    values = p.unpack_touch(data)
    assert values[0] == 0x123 and values[1] == 0x456
    assert np.all(values[2:] == 0)
    assert p.pack_touch(values) == data


def test_touch_round_trip_covers_full_12_bit_range_and_order():
    rng = np.random.default_rng(3)
    values = rng.integers(0, 4096, size=30)
    values[0], values[29] = 4095, 0
    packed = p.pack_touch(values)
    assert len(packed) == 45
    np.testing.assert_array_equal(p.unpack_touch(packed), values)
    with pytest.raises(ValueError):
        p.pack_touch(np.full(30, 4096))


def _hand_built_variant1_reply() -> bytes:
    frame = bytearray(72)
    frame[0] = 0x10  # header
    frame[1:3] = bytes.fromhex("9919")  # index position 6553 counts = 29.999 deg
    frame[3:5] = bytes.fromhex("6C02")  # index current 620 counts = 0.999 A
    frame[21:23] = bytes.fromhex("CDCC")  # thumb rotator -13107 counts = -60 deg (hardware sign)
    frame[25:28] = bytes.fromhex("236145")  # touch index 0 = 0x123, index 1 = 0x456
    frame[70] = 0x00  # status
    # sum: 0x10+0x99+0x19+0x6C+0x02+0xCD+0xCC+0x23+0x61+0x45 = 914 = 3*256 + 146
    frame[71] = 256 - 146  # = 0x6E, brings the sum to 1024
    return bytes(frame)


def test_variant1_reply_parses_hand_built_frame():
    frame = _hand_built_variant1_reply()
    assert frame[71] == 0x6E and sum(frame) % 256 == 0
    r = p.parse_reply(frame, 1)
    assert r.header == 0x10
    assert r.positions_deg_hw[0] == pytest.approx(6553 * 150 / 32767)
    assert r.positions_deg_hw[5] == pytest.approx(-13107 * 150 / 32767)
    assert r.currents_a[0] == pytest.approx(620 / 620.606079)
    assert r.velocities_dps_hw is None
    assert r.touch[0] == 0x123 and r.touch[1] == 0x456 and r.touch.sum() == 0x123 + 0x456
    # hato convention: the rotator is positive
    ours = p.from_hardware_deg(r.positions_deg_hw)
    assert ours[5] == pytest.approx(60.0, abs=0.01) and ours[0] == pytest.approx(30.0, abs=0.01)


def test_variant2_carries_velocity_instead_of_current():
    frame = bytearray(72)
    frame[0] = 0x11
    frame[3:5] = (4 * 1092).to_bytes(2, "little", signed=True)  # index velocity counts
    frame[71] = p.checksum(frame[:71])
    r = p.parse_reply(bytes(frame), 2)
    assert r.currents_a is None
    assert r.velocities_dps_hw[0] == pytest.approx(4 * 1092 * 3000 / 32767 / 4)


def test_reply_round_trip_all_variants():
    pos = np.array([10.0, 20.0, 30.0, 40.0, 50.0, -60.0])
    touch = np.arange(30) * 100
    for variant in (1, 2, 3):
        frame = p.encode_reply(
            variant, pos, currents_a=np.full(6, 0.5), velocities_dps_hw=np.full(6, -12.0),
            touch=touch, status=0x03,
        )
        assert len(frame) == p.REPLY_LENGTH[variant]
        r = p.parse_reply(frame, variant)
        np.testing.assert_allclose(r.positions_deg_hw, pos, atol=0.005)
        assert r.status == 0x03
        if variant in (1, 2):
            np.testing.assert_array_equal(r.touch, touch)
        else:
            assert r.touch is None
        if variant in (2, 3):
            np.testing.assert_allclose(r.velocities_dps_hw, -12.0, atol=0.05)
        if variant in (1, 3):
            np.testing.assert_allclose(r.currents_a, 0.5, atol=0.002)


def test_corrupt_and_short_replies_are_refused_with_a_reason():
    good = _hand_built_variant1_reply()
    bad = bytearray(good)
    bad[10] ^= 0x01
    with pytest.raises(p.ProtocolError, match="checksum") as e:
        p.parse_reply(bytes(bad), 1)
    assert e.value.reason == "checksum"
    with pytest.raises(p.ProtocolError, match="short reply.*72 bytes, got 40") as e:
        p.parse_reply(good[:40], 1)
    assert e.value.reason == "short"
    with pytest.raises(p.ProtocolError, match="long") as e:
        p.parse_reply(good + b"\x00", 1)
    # a variant-3 reply where variant 1 is expected is refused on length
    with pytest.raises(p.ProtocolError, match="short"):
        p.parse_reply(p.encode_reply(3, np.zeros(6)), 1)


def test_a_misaligned_frame_with_a_valid_checksum_is_refused_on_its_header():
    good = _hand_built_variant1_reply()
    stream = good + good
    # every 72-byte window of two back-to-back replies that passes the additive checksum but does
    # not start at a frame boundary must still be refused
    passing = [k for k in range(1, 72) if p.frame_sum_ok(stream[k:k + 72])]
    assert passing, "the test stream needs a misaligned window that passes the checksum"
    for k in passing:
        with pytest.raises(p.ProtocolError, match="misaligned") as e:
            p.parse_reply(stream[k:k + 72], 1)
        assert e.value.reason == "misaligned"
    # a right-sum frame with another variant's header
    wrong = p.encode_reply(1, np.zeros(6), header=0x11)
    assert p.frame_sum_ok(wrong)
    with pytest.raises(p.ProtocolError, match="header byte 0x11, expected 0x10"):
        p.parse_reply(wrong, 1)


def test_thumb_rotator_sign_flips_only_the_rotator():
    ours = np.array([10.0, 20.0, 30.0, 40.0, 50.0, 60.0])
    hw = p.to_hardware_deg(ours)
    np.testing.assert_array_equal(hw, [10, 20, 30, 40, 50, -60])
    np.testing.assert_array_equal(p.from_hardware_deg(hw), ours)
    assert rig.HAND_JOINTS[p.THUMB_ROTATOR] == "thumb_rotator"


def test_byte_stuffing_hand_example_and_streaming_unstuffer():
    payload = bytes([0x01, 0x7E, 0x02, 0x7D, 0x03])
    stuffed = p.stuff(payload)
    assert stuffed == bytes.fromhex("7E 01 7D5E 02 7D5D 03 7E")
    u = p.Unstuffer()
    # noise before the frame, then the frame split at the escape byte
    assert u.feed(b"\x11\x22" + stuffed[:3]) == []
    assert u.feed(stuffed[3:]) == [payload]
    assert u.dropped_bytes == 2


def test_unstuffer_splits_back_to_back_frames_and_survives_real_frames():
    cmd = p.encode_position_command([150.0, 0, 0, 0, 0, -0.1])
    reply = p.encode_reply(1, [0, 0, 0, 0, 0, 0], touch=np.full(30, 0x7E7))  # 0x7E inside
    assert 0x7E in reply
    stream = p.stuff(cmd) + p.stuff(reply) + p.stuff(reply)
    u = p.Unstuffer()
    frames = []
    for i in range(0, len(stream), 7):  # arbitrary chunking
        frames += u.feed(stream[i : i + 7])
    assert frames == [cmd, reply, reply]
    assert p.parse_reply(frames[1], 1).touch[0] == 0x7E7


def test_unstuffer_drops_over_long_garbage_and_resyncs():
    u = p.Unstuffer(max_frame=80)
    assert u.feed(b"\x7e" + bytes(200)) == []
    frame = p.encode_reply(1, np.zeros(6))
    assert u.feed(p.stuff(frame)) == [frame]
