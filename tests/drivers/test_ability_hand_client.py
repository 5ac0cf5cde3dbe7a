"""The hand client end to end over a pseudo-terminal against a simulated Ability Hand."""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
import pytest
from fake_ability_hand import SimulatedAbilityHand
from hato_drivers.ability_hand.client import (
    HandClient,
    open_serial,
    reorder_by_name,
    resolve_port,
)

from hato import rig

# A reply the simulated hand does send arrives well within this, even when the simulated hand's
# thread waits behind other work on a busy machine (tests that expect no reply use less).
TIMEOUT = 2.0


@pytest.fixture(params=[False, True], ids=["plain", "stuffed"])
def hand_and_client(request):
    stuffing = request.param
    touch = np.arange(30) * 37 + 200
    hand = SimulatedAbilityHand(byte_stuffing=stuffing, touch=touch)
    port = open_serial(hand.path)
    client = HandClient(port, byte_stuffing=stuffing, reply_timeout_s=TIMEOUT,
                        unresponsive_after_s=0.3)
    yield hand, client
    client.close()
    hand.close()


def test_target_reaches_the_hand_with_rotator_negated_and_reading_comes_back(hand_and_client):
    hand, client = hand_and_client
    sent = client.set_target_deg([30, 40, 50, 60, 45, 100])
    res = client.step()
    assert res.error is None, res.error
    cmd = hand.commands[-1]
    assert cmd.reply_variant == 1 and cmd.address == 0x50
    np.testing.assert_allclose(cmd.deg_hw, [30, 40, 50, 60, 45, -100], atol=0.005)
    r = res.reading
    np.testing.assert_allclose(r.positions_deg, sent, atol=0.01)  # rotator positive again
    np.testing.assert_array_equal(r.touch, hand.touch)
    # the rotator's current reads negative on the hand, positive here like its angle
    np.testing.assert_allclose(r.currents_a, [0.1, 0.2, 0.3, 0.4, 0.5, 0.6], atol=0.002)
    np.testing.assert_allclose(r.positions_rad, np.deg2rad(r.positions_deg))
    assert client.stats.good == 1 and client.stats.dropped_total == 0


def test_targets_are_clipped_to_rig_range_and_floor(hand_and_client):
    hand, client = hand_and_client
    sent = client.set_target_deg([0.0, 200.0, -10.0, 50.0, 95.0, 130.0])
    np.testing.assert_array_equal(sent, [5.0, 110.0, 5.0, 50.0, 90.0, 120.0])
    assert client.step().error is None
    np.testing.assert_allclose(hand.commands[-1].deg_hw, [5, 110, 5, 50, 90, -120], atol=0.005)
    with pytest.raises(ValueError, match="non-finite"):
        client.set_target_deg([np.inf, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(client.target_deg, sent)  # the bad target changed nothing


def test_corrupt_short_and_missing_replies_are_counted_and_dropped(hand_and_client):
    hand, client = hand_and_client
    client.set_target_deg([20] * 6)
    first = client.step().reading
    assert first is not None
    hand.queue_faults("checksum", "short", "silent", "misaligned", "ok")
    client.set_target_deg([60] * 6)
    results = [client.step() for _ in range(5)]
    assert [r.reading is None for r in results] == [True, True, True, True, False]
    assert client.stats.dropped == {"checksum": 1, "short": 1, "timeout": 1, "misaligned": 1}
    assert "checksum" in results[0].error and "short" in results[1].error
    assert "misaligned" in results[3].error
    # while replies were bad, the last good reading stood
    assert results[4].reading.sequence == first.sequence + 1
    np.testing.assert_allclose(client.last_good.positions_deg[:5], 60, atol=0.01)


def test_a_hand_that_stops_answering_is_reported_once_and_recovery_too(hand_and_client):
    hand, client = hand_and_client
    client.set_target_deg([20] * 6)
    assert client.step().reading is not None
    hand.silent = True
    events = [client.step().event for _ in range(2)]  # each timeout is longer than 0.3 s
    assert events.count("unresponsive") == 1
    assert not client.responsive
    hand.silent = False
    res = client.step()
    assert res.event == "recovered" and client.responsive and res.reading is not None


def test_a_stale_command_stream_holds_the_measured_position_and_a_new_target_resumes():
    hand = SimulatedAbilityHand(follow_commands=False,
                                positions_deg_hw=np.array([30, 31, 32, 33, 34, -35.0]))
    try:
        client = HandClient(open_serial(hand.path), reply_timeout_s=TIMEOUT,
                            command_timeout_s=0.05,
                            initial_target_deg=rig.hand_norm_to_deg(rig.HAND_RESET_NORM))
        # the initial (reset) target never goes stale: no stream has started yet
        first = [client.step() for _ in range(3)]
        assert all(r.command_event is None for r in first) and not client.holding
        client.set_target_deg([90] * 6)
        events = []
        deadline = time.monotonic() + 10.0  # the 50 ms timeout passes, however slow the machine
        while "stale" not in events and time.monotonic() < deadline:
            events.append(client.step().command_event)
        assert events.count("stale") == 1 and client.holding
        np.testing.assert_allclose(hand.commands[-1].deg_hw, [30, 31, 32, 33, 34, -35],
                                   atol=0.01)
        for _ in range(3):  # it keeps holding, and says so once
            assert client.step().command_event is None
        np.testing.assert_allclose(hand.commands[-1].deg_hw[:5], [30, 31, 32, 33, 34], atol=0.01)
        assert client.stats.stale_holds == 1
        client.set_target_deg([70] * 6)
        assert client.step().command_event == "resumed" and not client.holding
        np.testing.assert_allclose(hand.commands[-1].deg_hw[:5], 70, atol=0.01)
        with pytest.raises(ValueError, match="command_timeout"):
            HandClient(open_serial(hand.path), command_timeout_s=0.0)
        client.close()
    finally:
        hand.close()


def test_nothing_is_sent_before_a_target_and_variant2_gives_velocity():
    hand = SimulatedAbilityHand()
    try:
        client = HandClient(open_serial(hand.path), reply_variant=2, reply_timeout_s=TIMEOUT)
        res = client.step()
        assert res.reading is None and res.error == "no target yet" and res.event is None
        assert client.stats.sent == 0
        client.set_target_deg(rig.hand_norm_to_deg(rig.HAND_RESET_NORM))
        r = client.step().reading
        assert hand.commands[-1].reply_variant == 2
        assert r.currents_a is None and r.touch is not None
        np.testing.assert_allclose(r.velocities_dps, [10, 20, 30, 40, 50, 60], atol=0.05)
        np.testing.assert_allclose(r.velocities_rad_s, np.deg2rad(r.velocities_dps))
        client.close()
    finally:
        hand.close()


def test_reply_from_another_address_is_not_answered():
    hand = SimulatedAbilityHand(address=0x51)
    try:
        client = HandClient(open_serial(hand.path), address=0x50, reply_timeout_s=0.05)
        client.set_target_deg([10] * 6)
        assert client.step().error == "timeout"
        client.close()
    finally:
        hand.close()


def test_port_lookup_by_path_vid_pid_and_name():
    ports = [
        SimpleNamespace(device="/dev/ttyUSB0", vid=0x0403, pid=0x6001, serial_number="A10K",
                        description="FT232R USB UART", product="FT232R", manufacturer="FTDI"),
        SimpleNamespace(device="/dev/ttyUSB1", vid=0x0403, pid=0x6001, serial_number="B20Q",
                        description="FT232R USB UART", product="FT232R", manufacturer="FTDI"),
        SimpleNamespace(device="/dev/ttyACM0", vid=0x2341, pid=0x0043, serial_number="X",
                        description="Arduino Uno", product=None, manufacturer=None),
    ]
    assert resolve_port("/dev/serial/by-id/usb-FTDI", ports) == "/dev/serial/by-id/usb-FTDI"
    assert resolve_port("0403:6001:B20Q", ports) == "/dev/ttyUSB1"
    assert resolve_port("arduino", ports) == "/dev/ttyACM0"
    assert resolve_port("A10K", ports) == "/dev/ttyUSB0"
    with pytest.raises(LookupError, match="ambiguous.*ttyUSB0.*ttyUSB1"):
        resolve_port("0403:6001", ports)
    with pytest.raises(LookupError, match="no serial adapter matches 'psyonic'.*ttyACM0"):
        resolve_port("psyonic", ports)
    with pytest.raises(ValueError, match="empty"):
        resolve_port("", ports)


def test_open_serial_names_a_missing_port():
    with pytest.raises(RuntimeError, match="/dev/does-not-exist"):
        open_serial("/dev/does-not-exist")


def test_command_joint_state_reordering():
    names = rig.hand_joint_names("left")
    shuffled = names[::-1]
    values = np.arange(6.0)
    np.testing.assert_array_equal(reorder_by_name("left", shuffled, values), values[::-1])
    np.testing.assert_array_equal(reorder_by_name("left", [], values), values)
    with pytest.raises(ValueError, match="lacks joints"):
        reorder_by_name("left", rig.hand_joint_names("right"), values)
    with pytest.raises(ValueError, match="expected 6"):
        reorder_by_name("left", [], values[:4])

