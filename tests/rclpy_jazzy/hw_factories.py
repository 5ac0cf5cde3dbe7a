"""Node factories for the hardware drivers on their test doubles (tests/drivers), for
``harness.py --factory``: the fake RTDE controller, a simulated Ability Hand on a
pseudo-terminal, a stand-in pyrealsense2."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "drivers"))

SERIAL = "123456789012"


def ur5e_driver():
    from fake_rtde import FakeRTDEControl, FakeRTDEReceive
    from hato_drivers.ur5e_driver import Ur5eDriver

    from hato import rig

    recv = FakeRTDEReceive(rig.arm_reset_rad("left"))
    ctrl = FakeRTDEControl(None, recv)
    return lambda: Ur5eDriver(control=ctrl, receive=recv)


def ability_hand_driver():
    from fake_ability_hand import SimulatedAbilityHand
    from hato_drivers.ability_hand_driver import AbilityHandDriver

    from hato.graph import Parameter

    hand = SimulatedAbilityHand()
    ability_hand_driver.hand = hand  # keep the pseudo-terminal open
    return lambda: AbilityHandDriver(parameter_overrides=[Parameter("port", value=hand.path)])


def realsense_camera():
    from fake_realsense import make_fake_rs
    from hato_drivers.realsense_camera import RealSenseCameraNode

    from hato.graph import Parameter

    rng = np.random.default_rng(0)
    frames = [(rng.integers(0, 256, (480, 640, 3), dtype=np.uint8),
               rng.integers(0, 5000, (480, 640), dtype=np.uint16)) for _ in range(3)]
    rs = make_fake_rs(serials=[SERIAL], frames=frames)
    return lambda: RealSenseCameraNode(rs=rs, parameter_overrides=[
        Parameter("serial", value=SERIAL), Parameter("publish_compressed", value=True)])


FACTORIES = {"hato_drivers.ur5e_driver": "ur5e_driver",
             "hato_drivers.ability_hand_driver": "ability_hand_driver",
             "hato_drivers.realsense_camera": "realsense_camera"}
