"""Controller samples <-> ROS messages (PoseStamped + hato_msgs/ControllerInput)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hato.graph import convert
from hato.graph.msgs import get_message
from hato_teleop.oculus import ControllerState

QUEST_FRAME = "quest"  # the headset's tracking frame


def controller_input_msg(c: ControllerState, stamp: Any) -> Any:
    msg = get_message("hato_msgs/msg/ControllerInput")()
    msg.header.stamp = stamp
    msg.header.frame_id = QUEST_FRAME
    msg.trigger = float(c.trigger)
    msg.grip = float(c.grip)
    msg.thumbstick = np.array([c.thumbstick[0], c.thumbstick[1]], dtype=np.float32)
    msg.primary_button = bool(c.primary_button)
    msg.secondary_button = bool(c.secondary_button)
    msg.thumbstick_pressed = bool(c.thumbstick_pressed)
    msg.thumb_rest_touched = bool(c.thumb_rest_touched)
    msg.trigger_pressed = bool(c.trigger_pressed)
    msg.grip_pressed = bool(c.grip_pressed)
    return msg


def controller_pose_msg(c: ControllerState, stamp: Any) -> Any:
    return convert.pose_stamped(c.pose, QUEST_FRAME, stamp)


def read_input(msg: Any) -> tuple[float, float, np.ndarray]:
    """(trigger, grip, thumbstick) from a ControllerInput; ValueError on non-finite values."""
    trig, grip = float(msg.trigger), float(msg.grip)
    stick = np.asarray(msg.thumbstick, dtype=float).reshape(-1)
    if stick.shape != (2,):
        raise ValueError(f"thumbstick has {stick.size} values, expected 2")
    if not (math.isfinite(trig) and math.isfinite(grip) and np.all(np.isfinite(stick))):
        raise ValueError(f"non-finite controller input: trigger={trig} grip={grip} "
                         f"thumbstick={stick.tolist()}")
    return trig, grip, stick
