"""wine_pouring: the right hand takes the bottle, the left hand the cup; pour, put both back."""

from __future__ import annotations

import math

import numpy as np

from hato.robot import ability_hand
from hato_teleop.scripted import (
    ArmAction,
    OperatorObservation,
    Phase,
    Target,
    grasp_in_hand,
    hand_frame,
    moved,
)

UP = np.array([0.0, 0.0, 1.0])
FINGERS = np.array([0.0, -1.0, 0.0])  # both hands point their fingers away from the robot
PALM_IN = np.array([-1.0, 0.0, 0.0])  # both palms face -x: each hand stands on its object's +x
# The opposed grasp (bench/bottle_grasp.py): the thumb aimed in the air as a post on the wrist
# side, the hand brought down beside the object, then the thumb flexes round the far side and
# the fingers close. The object's axis sits ALONG from the flange along the fingers, GAP off the
# palm pad; the grasp centre is *_HEIGHT above the object's base.
THUMB_POST = (0.0, 0.9)
THUMB_WRAP = (0.55, 0.9)
CUP_THUMB_WRAP, CUP_GRIP = (0.45, 0.9), 0.6  # the light cup: a softer squeeze shoves it less
ALONG, GAP = 0.137, 0.005
BOTTLE_HEIGHT, CUP_HEIGHT = 0.085, 0.045
TILT = math.radians(150.0)  # the pour: the right palm turns up, the neck points +x and down


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _side_grasp(axis_point: np.ndarray, radius: float, along: float, gap: float) -> np.ndarray:
    """Grasp-centre pose (world) of a hand on an upright object's +x side: palm facing -x,
    fingers along -y, the object's axis ``along`` out along the fingers and ``gap`` off the
    palm pad; ``axis_point`` is the point of the axis level with the flange."""
    hand = hand_frame(FINGERS, PALM_IN, np.zeros(3))
    off = ability_hand.PALM_PAD_Y + radius + gap
    hand[:3, 3] = axis_point - hand[:3, 1] * off - hand[:3, 2] * along
    return hand @ grasp_in_hand()


def _upright(up: np.ndarray) -> np.ndarray:
    """The smallest rotation that takes the direction ``up`` to the vertical."""
    up = np.asarray(up, dtype=float) / np.linalg.norm(up)
    axis = np.cross(up, UP)
    s, c = float(np.linalg.norm(axis)), float(up @ UP)
    if s < 1e-9:
        return np.eye(3)
    k = axis / s
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + s * kx + (1.0 - c) * kx @ kx


def _about_axis(pose: np.ndarray, point: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """``pose`` turned by ``rot`` about ``point`` (world)."""
    out = pose.copy()
    out[:3, :3] = rot @ pose[:3, :3]
    out[:3, 3] = point + rot @ (pose[:3, 3] - point)
    return out


def plan_wine_pouring(obs: OperatorObservation, rng: np.random.Generator) -> list[Phase]:
    """Both hands come down beside their objects (thumbs aimed as posts), close and lift; the
    right hand brings the bottle where turning it will put the neck's mouth over the cup (aimed
    from where the bottle sits in the hand and where the cup is), turns its palm up about the
    fingers (TILT) and holds while the beads run out, turns back, and both hands set their
    objects down on the stool, let go and back off."""
    from hato_sim.tasks import WinePouring

    W = WinePouring
    bottle_r, cup_r = W.BOTTLE_R + 0.004, W.CUP_R + 0.004
    along = ALONG + rng.uniform(-0.002, 0.002)
    h_b = BOTTLE_HEIGHT + rng.uniform(-0.005, 0.005)
    h_c = CUP_HEIGHT + rng.uniform(-0.003, 0.003)
    mouth = W.BOTTLE_H + W.NECK_H  # the mouth above the bottle's base
    # Hands come down from clear above their objects: the thumb post below the bottle hand
    # (thumb down) must pass over the neck while the hand turns into its grasp.
    above_b = mouth - h_b + 0.07 + rng.uniform(0.0, 0.02)
    above_c = 0.10 + rng.uniform(0.0, 0.02)
    lift_b = 0.17 + rng.uniform(0.0, 0.02)  # the bottle's rise before the pour
    # The cup's base above the stool while pouring: clear of the pickup's lift (hato_sim.tasks
    # LIFT_M) with room for the cup sagging in the hand.
    cup_rise = 0.07 + rng.uniform(0.0, 0.01)
    rim_gap = 0.03 + rng.uniform(0.0, 0.01)  # the mouth above the cup's rim at the pour
    # The mouth this far along x from the cup's axis: the beads leave the neck moving +x.
    lead = -0.032 + rng.uniform(-0.004, 0.004)
    thumb_r = tuple(THUMB_POST + rng.uniform(-0.02, 0.02, 2))
    wrap_r = tuple(THUMB_WRAP + rng.uniform(-0.03, 0.03, 2))
    thumb_l = tuple(THUMB_POST + rng.uniform(-0.02, 0.02, 2))
    wrap_l = tuple(CUP_THUMB_WRAP + rng.uniform(-0.03, 0.03, 2))
    bottle0 = obs.objects["bottle"][:3, 3].copy()
    cup0 = obs.objects["cup"][:3, 3].copy()
    cup_down = cup0 + UP * 0.003
    aim: dict[str, np.ndarray] = {}  # the pour's pivot and upright pose, fixed by "to_pour"

    def bottle_at(base: np.ndarray, dz: float = 0.0) -> Target:
        return lambda o: _side_grasp(base + UP * (h_b + dz), bottle_r, along, GAP)

    def cup_at(base: np.ndarray, dz: float = 0.0) -> Target:
        return lambda o: _side_grasp(base + UP * (h_c + dz), cup_r, along, GAP)

    def mouth_shift(o: OperatorObservation, turn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # Turn the bottle as it sits in the hand by ``turn`` about its axis at the hand: the
        # pivot, and the shift that would put the turned mouth over the cup.
        b = o.objects["bottle"]
        pivot = b[:3, 3] + b[:3, 2] * h_b
        turned_mouth = pivot + turn @ (b[:3, 2] * mouth + b[:3, 3] - pivot)
        goal = o.objects["cup"][:3, 3] + [lead, 0.0, W.CUP_H + rim_gap]
        return pivot, goal - turned_mouth

    def to_pour(o: OperatorObservation) -> np.ndarray:
        # Where the hand, still upright, must be for the whole turn to end over the cup.
        pivot, d = mouth_shift(o, _rot_y(TILT))
        aim["pivot"], aim["upright"] = pivot + d, o.grasp_world("right").copy()
        aim["upright"][:3, 3] += d
        return aim["upright"]

    def put(side: str, obj: str, goal: np.ndarray) -> Target:
        # Carry the object, as it now sits in the hand, so that it stands upright with its base
        # at ``goal`` (an object that turned in the hand is turned back by turning the hand).
        def f(o: OperatorObservation) -> np.ndarray:
            t = o.objects[obj]
            out = _about_axis(o.grasp_world(side), t[:3, 3], _upright(t[:3, 2]))
            out[:3, 3] += goal - t[:3, 3]
            return out
        return f

    def tilted(frac: float) -> Target:
        return lambda o: _about_axis(aim["upright"], aim["pivot"], _rot_y(frac * TILT))

    def pour_from(done: float) -> Target:
        # Aimed again part way over (the bottle slides in the hand as it turns): turn the rest
        # of the way about the bottle as it now sits, shifted so the mouth ends over the cup.
        def f(o: OperatorObservation) -> np.ndarray:
            rest = _rot_y((1.0 - done) * TILT)
            pivot, d = mouth_shift(o, rest)
            out = _about_axis(o.grasp_world("right"), pivot, rest)
            out[:3, 3] += d
            return out
        return f

    R, L = "right", "left"
    return [
        # High over the objects first: an arm turning its hand into the grasp on the way must
        # not sweep its wrist through the bottle's neck.
        Phase("reach", 1.8, {R: ArmAction(bottle_at(bottle0, above_b + 0.12), grip=0.0,
                                               thumb=thumb_r),
                             L: ArmAction(cup_at(cup0, above_c + 0.12), grip=0.0,
                                          thumb=thumb_l)}),
        Phase("over", 0.8, {R: ArmAction(bottle_at(bottle0, above_b), straight=True),
                            L: ArmAction(cup_at(cup0, above_c), straight=True)}),
        Phase("descend", 1.6, {R: ArmAction(bottle_at(bottle0), correct=False, thumb_off=True,
                                            straight=True),
                               L: ArmAction(cup_at(cup0), correct=False, thumb_off=True,
                                            straight=True)},
              settle=0.2),
        Phase("wrap", 0.6, {R: ArmAction(None, thumb=wrap_r), L: ArmAction(None, thumb=wrap_l)},
              settle=0.2),
        Phase("grasp", 0.6, {R: ArmAction(None, grip=1.0, thumb_off=True),
                             L: ArmAction(None, grip=CUP_GRIP, thumb_off=True)}, settle=0.3),
        Phase("lift", 1.5, {R: ArmAction(moved(R, [0.0, 0.0, lift_b]), correct=False),
                            L: ArmAction(moved(L, [0.0, 0.0, cup_rise]), correct=False)},
              settle=0.2),
        Phase("to_pour", 1.0, {R: ArmAction(to_pour, correct=False)}, settle=0.2),
        Phase("tilt", 1.2, {R: ArmAction(tilted(0.5), correct=False)}),
        Phase("pour", 1.2, {R: ArmAction(pour_from(0.5), correct=False)}, settle=2.5),
        Phase("untilt", 1.6, {R: ArmAction(tilted(0.0), correct=False)}, settle=0.3),
        # The bottle's base pressed onto the stool before the fingers open: released above it,
        # a bottle that turned in the hand lands on one edge and tips.
        Phase("set_down", 1.6, {R: ArmAction(put(R, "bottle", bottle0 - UP * 0.002),
                                             correct=False),
                                L: ArmAction(put(L, "cup", cup_down), correct=False)},
              settle=0.3),
        # Let go: the fingers open first (the bottle's palm easing off it, so as not to shove
        # it over), then the thumbs unflex back to posts (a rotator swinging back would drag
        # the object), then the hands back off before they rise.
        Phase("unwrap", 1.0, {R: ArmAction(None, thumb=thumb_r),
                              L: ArmAction(None, thumb=thumb_l)}, settle=0.2),
        Phase("release", 1.2, {R: ArmAction(moved(R, [0.008, 0.0, 0.0]), grip=0.0,
                                            correct=False, straight=True),
                               L: ArmAction(None, grip=0.0)}, settle=0.3),
        # The bottle hand stands between the bottle and the cup: it backs off a little and
        # slides back along its fingers (towards the robot), out from beside the bottle.
        Phase("back_off", 0.8, {R: ArmAction(moved(R, [0.015, 0.06, 0.0]), correct=False),
                                L: ArmAction(moved(L, [0.04, 0.05, 0.0]), correct=False)}),
        Phase("away", 0.8, {R: ArmAction(moved(R, [0.0, 0.0, 0.10]), correct=False,
                                         thumb=(0.0, 0.0)),
                            L: ArmAction(moved(L, [0.0, 0.0, 0.10]), correct=False,
                                         thumb=(0.0, 0.0))}, settle=1.5),
    ]
