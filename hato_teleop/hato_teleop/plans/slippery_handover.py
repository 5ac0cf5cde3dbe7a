"""slippery_handover: the right hand picks the object up, the left hand takes it over."""

from __future__ import annotations

import numpy as np

from hato_teleop.scripted import (
    ArmAction,
    OperatorObservation,
    Phase,
    Target,
    axis_x,
    hand_frame,
    jittered,
    moved,
    position,
)

# Thumb (flexor, rotator) aimed in the air before each grasp, per thumb model. The earlier thumb
# lies behind the object for both hands. Psyonic's longer one: the picking hand's barely flexed
# behind the object, the receiving hand's swung all the way under the palm and unflexed so that
# it does not push the object out of the other hand; chosen for tolerance, since a policy
# trained on these demonstrations does not place a hand as exactly as this script does (the
# settings that do best when each grasp is missed by a centimetre and a few degrees).
GRASP_THUMB = {"ability": (0.45, 0.27), "psyonic": (0.1, 0.3)}
RECEIVE_THUMB = {"ability": (0.45, 0.27), "psyonic": (0.0, 0.9)}


def plan_slippery_handover(obs: OperatorObservation, rng: np.random.Generator) -> list[Phase]:
    """The right hand takes the object off the box with a wrapping grasp on one half (palm on
    top, fingers curled over the far side, thumb behind), lifts it between the arms; the left
    hand takes the free half the same way, the right lets go and moves away.

    The thumb is aimed while the hand is in the air, then the operator lets go of the stick:
    the fingers close the object against a thumb that holds its place. A thumb that keeps
    chasing what it read a moment ago (the readings lag through the graph) is what lets a
    slippery object go.
    """
    down = np.array([0.0, 0.0, -1.0])
    above = 0.08 + rng.uniform(-0.01, 0.02)
    # The finger roots stop a little short of the object's axis, the palm just above its top.
    palm_in = -0.015 + rng.uniform(-0.003, 0.003)
    dz = 0.007
    # Each hand takes one half, its thumb on the middle side.
    right_off = 0.045 + rng.uniform(-0.005, 0.005)
    left_off = 0.045 + rng.uniform(-0.005, 0.005)
    # Carried high and clear of the box: a held end that sags must not land on it.
    lift_to = np.array([rng.uniform(-0.08, -0.04), -0.47 + rng.uniform(-0.02, 0.02),
                        1.03 + rng.uniform(-0.02, 0.02)])
    jitter = rng.uniform(-0.03, 0.03, size=2)
    thumb = jittered(GRASP_THUMB[obs.thumb], jitter)
    flex, rot = jittered(RECEIVE_THUMB[obs.thumb], jitter)
    receive_thumb = (max(0.0, flex), rot)
    pre = 0.3  # fingers pre-shaped while reaching

    def across(o: OperatorObservation, toward_left: bool) -> tuple[np.ndarray, np.ndarray]:
        ax = axis_x(o.objects["object"]).copy()
        ax[2] = 0.0
        ax /= np.linalg.norm(ax)
        if (ax[0] < 0) == toward_left:
            ax = -ax
        fd = np.cross(ax, [0.0, 0.0, 1.0])  # horizontal, across the object
        return ax, (fd if fd[1] < 0 else -fd)  # fingers away from the robot (-y)

    def wrap(side: str, along: float, dz: float) -> Target:
        def f(o: OperatorObservation) -> np.ndarray:
            ax, fd = across(o, side == "left")
            p = position(o.objects["object"]) + along * ax + palm_in * fd + [0.0, 0.0, dz]
            return hand_frame(fd, down, p)
        return f

    def carried(o: OperatorObservation) -> np.ndarray:
        out = o.grasp_world("right").copy()
        out[:3, 3] = lift_to
        return out

    grip_r = 0.9 + float(rng.uniform(-0.03, 0.03))
    grip_l = 0.9 + float(rng.uniform(-0.03, 0.03))
    R, L = "right", "left"
    return [
        Phase("reach", 1.4, {R: ArmAction(wrap(R, right_off, above), grip=pre, thumb=thumb)}),
        Phase("descend", 0.9, {R: ArmAction(wrap(R, right_off, dz), correct=False,
                                            thumb_off=True)}, settle=0.15),
        Phase("grasp", 0.5, {R: ArmAction(None, grip=grip_r)}, settle=0.3),
        Phase("lift", 1.0, {R: ArmAction(moved(R, [0.0, 0.0, 0.08]), correct=False)}),
        Phase("carry", 1.8, {R: ArmAction(carried, correct=False)}, settle=0.3),
        Phase("receive_reach", 1.4, {L: ArmAction(wrap(L, left_off, above), grip=pre,
                                                  thumb=receive_thumb)}),
        Phase("receive_descend", 0.8, {L: ArmAction(wrap(L, left_off, dz), correct=False,
                                                    thumb_off=True)}, settle=0.15),
        Phase("receive_grasp", 0.5, {L: ArmAction(None, grip=grip_l)}, settle=0.3),
        Phase("release", 0.6, {R: ArmAction(None, grip=0.0, thumb=(0.0, 0.0))}, settle=0.3),
        # Straight up first: the open fingers and thumb must not drag the object along.
        Phase("retreat", 0.8, {R: ArmAction(moved(R, [0.0, 0.0, 0.07]), correct=False)}),
        Phase("away", 0.8, {R: ArmAction(moved(R, [-0.10, 0.02, 0.02]), correct=False)},
              settle=1.5),
    ]
