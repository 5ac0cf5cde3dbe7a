"""steak_serving: the left hand holds the pan, the right hand scoops the steak with the spatula
and serves it onto the plate."""

from __future__ import annotations

import math

import numpy as np

from hato_teleop.scripted import (
    ArmAction,
    OperatorObservation,
    Phase,
    Target,
    hand_frame,
    jittered,
    moved,
    position,
)

DOWN = np.array([0.0, 0.0, -1.0])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _wrap_handle(o: OperatorObservation, tool: str, a, b, along: float,
                 dz: float, palm_in: float = -0.018) -> np.ndarray:
    """Grasp pose on a tool's handle (the axis from body point ``a`` to ``b``): palm on top,
    fingers across the handle pointing away from the robot, curled over its far side. The
    grasp centre stays ``-palm_in`` short of the axis, so the thumb comes down on the near
    side of the handle, not on top of it."""
    t = o.objects[tool]
    p0, p1 = t[:3, :3] @ a + t[:3, 3], t[:3, :3] @ b + t[:3, 3]
    ax = p1 - p0
    ax[2] = 0.0
    ax /= np.linalg.norm(ax)
    fd = np.cross(ax, [0.0, 0.0, 1.0])
    fd = fd if fd[1] < 0 else -fd
    return hand_frame(fd, DOWN, p0 + along * (p1 - p0) + palm_in * fd + [0.0, 0.0, dz])


def spatula_pose(tip: np.ndarray, heading: float, pitch: float) -> np.ndarray:
    """World pose of the spatula's body with its blade's leading edge (centre, bottom) at
    ``tip``, the blade leading along ``heading`` (yaw of the motion), nose down by ``pitch``."""
    from hato_sim.tasks import SteakServing

    cp, sp = math.cos(pitch), math.sin(pitch)
    # Body frame in the heading's vertical plane: x back along the handle and up, z the blade
    # normal.
    xb = np.array([-cp, 0.0, sp])
    zb = np.array([sp, 0.0, cp])
    r = _rot_z(heading) @ np.column_stack([xb, np.cross(zb, xb), zb])
    out = np.eye(4)
    out[:3, :3] = r
    out[:3, 3] = tip + r @ [SteakServing.BLADE_HALF[0], 0.0, 0.0]
    return out


# Thumb (flexor, rotator) aimed in the air before each hand takes its handle, per thumb model:
# Psyonic's longer thumb under the handle and barely flexed, so that the fingers close the handle
# against it.
PAN_THUMB = {"ability": (0.45, 0.27), "psyonic": (0.1, 0.4)}
SPATULA_THUMB = {"ability": (0.45, 0.27), "psyonic": (0.1, 0.4)}


def plan_steak_serving(obs: OperatorObservation, rng: np.random.Generator) -> list[Phase]:
    """Both hands take their tools (pan handle left, spatula handle right) and lift them; the pan
    goes back down and the left hand keeps holding it. The spatula goes into the pan steeply in
    front of the steak (as steep as the near rim needs), pushes the steak to just short of the
    far wall, then levels while it advances so the blade slides under the steak; it lifts the
    steak out, carries it over the plate, tips it off and backs away. Targets are aimed from
    where the spatula sits in the hand when each phase starts."""
    from hato_sim.tasks import SteakServing

    S = SteakServing
    floor_dz = 0.004  # the pan's floor above its base
    pan_r = S.PAN_R
    lift_pan = 0.05 + rng.uniform(0.0, 0.01)
    lift_spatula = 0.10 + rng.uniform(0.0, 0.02)
    grip_l = 0.9 + float(rng.uniform(-0.03, 0.03))
    grip_r = 0.9 + float(rng.uniform(-0.03, 0.03))
    jitter = rng.uniform(-0.03, 0.03, size=2)
    pan_thumb = jittered(PAN_THUMB[obs.thumb], jitter)
    spatula_thumb = jittered(SPATULA_THUMB[obs.thumb], jitter)
    press = float(rng.uniform(0.0, 0.001))  # how firmly the blade is held onto the floor
    n_strokes = 4
    push_gap = 0.015 + rng.uniform(0.0, 0.005)  # the steak stops short of the far wall
    pre = 0.1  # fingers barely curled on the way down: a curled finger meets the table first
    above = 0.07 + rng.uniform(-0.01, 0.01)
    pan_along = 0.55 + rng.uniform(-0.05, 0.05)
    spat_along = 0.75 + rng.uniform(-0.05, 0.05)  # towards the end: the hand stays off the rim
    # The spatula's handle axis (body x) between the neck and the end.
    h0 = np.array([S.BLADE_HALF[0] + 0.025, 0.0, S.NECK_RISE])
    h1 = np.array([S.BLADE_HALF[0] + 0.025 + S.HANDLE_LEN, 0.0, S.NECK_RISE + 0.01])
    pan_h0 = np.array([pan_r + 0.01, 0.0, S.PAN_HANDLE_Z[0]])
    pan_h1 = np.array([pan_r + 0.15, 0.0, S.PAN_HANDLE_Z[1]])
    heading = float(rng.uniform(-0.08, 0.08))  # the scoop runs along +x (away from the right arm)
    u = np.array([math.cos(heading), math.sin(heading), 0.0])

    state: dict[str, float] = {}
    a_end = 2 * pan_r - 0.012

    def pan_grasp(dz: float) -> Target:
        def f(o: OperatorObservation) -> np.ndarray:
            return _wrap_handle(o, "pan", pan_h0, pan_h1, pan_along, dz)
        return f

    def spat_grasp(dz: float) -> Target:
        def f(o: OperatorObservation) -> np.ndarray:
            return _wrap_handle(o, "spatula", h0, h1, spat_along, dz)
        return f

    def holding(o: OperatorObservation) -> np.ndarray:
        """The spatula's pose in the grasp frame, as seen now (it may have turned in the hand)."""
        return np.linalg.inv(o.grasp_world("right")) @ o.objects["spatula"]

    def steak_extent(o: OperatorObservation) -> float:
        st = o.objects["steak"]
        cx, cy = st[:3, 0] @ u, st[:3, 1] @ u
        return S.STEAK_HALF[0] * abs(cx) + S.STEAK_HALF[1] * abs(cy)

    def near_wall(o: OperatorObservation) -> np.ndarray:
        p = position(o.objects["pan"]).copy()
        p[2] += floor_dz
        return p - pan_r * u

    def scoop(a_of, h: float, pitch_of) -> Target:
        """Spatula tip ``a`` from the pan's near wall along the scoop, ``h`` above the floor."""
        def f(o: OperatorObservation) -> np.ndarray:
            a = a_of(o)
            tip = near_wall(o) + a * u + [0.0, 0.0, h]
            return spatula_pose(tip, heading, pitch_of(a)) @ np.linalg.inv(holding(o))
        return f

    def free_a(o: OperatorObservation) -> float:
        """Room between the near wall and the steak, along the scoop."""
        off = position(o.objects["steak"]) - position(o.objects["pan"])
        return float(pan_r + off @ u - steak_extent(o))

    def land_a(o: OperatorObservation) -> float:
        a = min(0.05, max(0.012, free_a(o) - 0.008))
        state["land"] = a
        return a

    def rim_pitch(a: float) -> float:
        """Steepest needed for the blade to clear the near rim with its tip ``a`` in."""
        return min(1.2, math.atan2(0.034, max(a, 1e-3)))

    def push_a(o: OperatorObservation) -> float:
        """Where the tip stands with the steak pushed to ``push_gap`` short of the far wall."""
        a = float(max(state.get("land", 0.03), 2 * pan_r - 2 * steak_extent(o) - push_gap))
        state["push"] = a
        return a

    def stroke_a(k: int, n: int):
        def f(o: OperatorObservation) -> float:
            return state["push"] + (a_end - state["push"]) * k / n
        return f

    def level(a: float) -> float:
        """Blade pitch with the tip ``a`` in: clear of the near rim, flat once the neck is over
        it."""
        if a <= 0.10:
            return rim_pitch(a)
        return max(0.05, rim_pitch(0.10) * (0.12 - a) / 0.02) if a < 0.12 else 0.05

    def carry(dz: float, pitch: float, toward_plate: bool) -> Target:
        def f(o: OperatorObservation) -> np.ndarray:
            hold = holding(o)
            spat = o.objects["spatula"]
            if toward_plate:
                # Put the steak's centre over the plate's centre.
                steak_in_spat = np.linalg.inv(spat) @ o.objects["steak"]
                want = spatula_pose(np.zeros(3), heading, pitch)
                steak_w = want @ steak_in_spat
                want[:3, 3] += (position(o.objects["plate"]) - steak_w[:3, 3])
                want[2, 3] += dz
            else:
                want = spatula_pose(np.zeros(3), heading, pitch)
                want[:3, 3] = spat[:3, 3] + [0.0, 0.0, dz]
            return want @ np.linalg.inv(hold)
        return f

    L, R = "left", "right"
    return [
        Phase("reach", 2.0, {L: ArmAction(pan_grasp(above), grip=pre, thumb=pan_thumb),
                             R: ArmAction(spat_grasp(above), grip=pre, thumb=spatula_thumb)}),
        Phase("descend", 1.0, {L: ArmAction(pan_grasp(0.0), correct=False, thumb_off=True),
                               R: ArmAction(spat_grasp(0.0), correct=False, thumb_off=True)},
              settle=0.15),
        Phase("grasp", 0.5, {L: ArmAction(None, grip=grip_l), R: ArmAction(None, grip=grip_r)},
              settle=0.3),
        Phase("lift", 1.0, {L: ArmAction(moved(L, [0.0, 0.0, lift_pan]), correct=False),
                            R: ArmAction(moved(R, [0.0, 0.0, lift_spatula]), correct=False)},
              settle=0.3),
        Phase("pan_down", 1.0, {L: ArmAction(moved(L, [0.0, 0.0, -lift_pan + 0.004]),
                                             correct=False)}),
        Phase("over_pan", 1.5, {R: ArmAction(scoop(land_a, 0.06, rim_pitch), correct=False)}),
        Phase("into_pan", 1.0, {R: ArmAction(scoop(lambda o: state["land"], 0.0, rim_pitch),
                                             correct=False)}, settle=0.1),
        Phase("push", 1.2, {R: ArmAction(scoop(push_a, 0.0, rim_pitch), correct=False)}),
        # Under the steak in short strokes, each aimed from where the turner sits in the hand
        # now (pushing turns and slides the handle in the fingers): the blade's edge stays on the
        # pan's floor, so it goes under the steak's edge, not over it. Aimed well below the floor
        # the arm would wedge the 2 mm blade into it until the grip gives and the turner snaps.
        *[Phase(f"slide_under{k}", 0.45, {R: ArmAction(scoop(stroke_a(k, n_strokes), -press,
                                                             level), correct=False)})
          for k in range(1, n_strokes + 1)],
        Phase("settle", 0.1, {}, settle=0.2),
        Phase("lift_steak", 1.2, {R: ArmAction(carry(0.09, -0.05, False), correct=False)}),
        Phase("to_plate", 2.0, {R: ArmAction(carry(0.08, -0.05, True), correct=False)},
              settle=0.3),
        Phase("lower", 1.0, {R: ArmAction(carry(0.025, -0.05, True), correct=False)},
              settle=0.2),
        Phase("tip_off", 1.2, {R: ArmAction(carry(0.025, 0.6, True), correct=False)},
              settle=0.3),
        Phase("back_off", 1.2, {R: ArmAction(moved(R, [-0.08, 0.0, 0.06]), correct=False)},
              settle=1.5),
    ]
