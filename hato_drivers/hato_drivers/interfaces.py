"""Which topics each hardware driver publishes and subscribes, from the topic table.

The driver nodes create their publishers and subscriptions from these functions, and a test
compares their union with what the sim bridge serves (``topics.RIG_STATE_TOPICS`` and
``topics.RIG_COMMAND_TOPICS``), so ``driver:=hw`` and ``driver:=sim`` stay interchangeable.
"""

from __future__ import annotations

from dataclasses import dataclass

from hato import rig, topics


@dataclass(frozen=True)
class DriverTopics:
    publishes: tuple[str, ...]
    subscribes: tuple[str, ...]


def ur5e_topics(side: str) -> DriverTopics:
    rig.check_side(side)
    return DriverTopics(
        publishes=(topics.arm_joint_states(side), topics.arm_eef_pose(side)),
        subscribes=(topics.arm_joint_command(side),),
    )


def ability_hand_topics(side: str) -> DriverTopics:
    rig.check_side(side)
    return DriverTopics(
        publishes=(topics.hand_joint_states(side), topics.hand_touch(side)),
        subscribes=(topics.hand_joint_command(side),),
    )


def camera_topics(camera: str) -> DriverTopics:
    """The camera's table topics. The optional compressed colour stream is not among them: it is
    off by default and has no sim counterpart."""
    if camera not in rig.CAMERAS:
        raise ValueError(f"camera must be one of {rig.CAMERAS}, got {camera!r}")
    return DriverTopics(
        publishes=(topics.camera_color(camera), topics.camera_depth(camera),
                   topics.camera_info(camera)),
        subscribes=(),
    )


def rig_drivers() -> dict[str, DriverTopics]:
    """Every hardware driver instance of the full rig (two arms, two hands, three cameras), keyed
    by the node names ``hato up --driver hw`` gives them."""
    out: dict[str, DriverTopics] = {}
    for side in rig.SIDES:
        out[f"{side}_ur5e_driver"] = ur5e_topics(side)
        out[f"{side}_hand_driver"] = ability_hand_topics(side)
    for cam in rig.CAMERAS:
        out[f"{cam}_camera"] = camera_topics(cam)
    return out


def published_topics() -> set[str]:
    return {name for d in rig_drivers().values() for name in d.publishes}


def subscribed_topics() -> set[str]:
    return {name for d in rig_drivers().values() for name in d.subscribes}
