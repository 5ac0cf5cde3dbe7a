"""Can one Ability Hand lift the wine-pouring bottle (0.59 kg with its beads) at its rated torques?

Constructed trials: the hand rides on a free body welded to a mocap body (no arm: only the hand's
own servos, at the gains and torque limits of hato.robot.ability_hand, and the rig's contact
defaults are measured); the task's bottle stands on a support in front of the palm, its axis
across the palm. Families of grasp, each closed and then lifted 12 cm:

- a side wrap of the body: thumb set, fingers closed at full grip, over a grid of placements (gap
  to the palm pad, height along the palm) and thumb settings;
- the same with the thumb aimed first and the fingers closed part way;
- a few of the first closed with gravity off ("floating": the hand closed around it, then
  gravity on: does it hold?);
- a wrap of the neck, lifted upright and lifted while tilting 120 degrees as a pour would;
- opposed: the thumb aimed first as a post on the wrist side, the hand brought in along the palm
  normal so the bottle comes between the post and the open fingers, then the thumb flexes over
  the far side and the fingers close; lifted, and lifted while tilting 120 degrees either way.

What it shows: the fingers are one-DOF hooks about 7.6 cm long that reach about 5 cm out from the
palm pad, short of the far side of a 7.6 cm body, so only a thumb that gets round the far side
can hold it. The earlier, shorter thumb model (``--thumb ability``) does not get there: one post
grasp in 180 lifts the bottle (untilted), the opposed grasp never; Psyonic's thumb chain (the
rig's, ``--thumb psyonic``, hato.robot.ability_hand.THUMB_*) does, and with it the opposed grasp
lifts the bottle and holds it through a tilt that turns the palm up.
A thumb that swings in from open runs into the standing bottle, so the other families fail with
either thumb. (An earlier version hung the hand on the mocap body itself; a mocap body has no
velocity in the solver, so friction never carried a held object along and nothing could be
lifted with any hand.)

Last line: one JSON object {"body_trials", "body_lifted", "body_best_rise_mm",
"body_floating_trials", "body_floating_lifted", "neck_lifted", "neck_tilted_held",
"thumb", "finger_torque_nm", "thumb_torque_nm", "opposed_trials", "opposed_lifted",
"opposed_palm_up_held", "opposed_palm_down_held", "thumb_reach_mm", "thumb_reach_along_mm"}
(neck counts over 4 trials: two thumb settings, closed standing and floating; opposed counts over
its grid, tilted ones each once per direction; held: rose at least 80% of the lift and moved
under 1 cm in the hand; the reach: how far the thumb's pad end gets in front of the palm pad,
over the palm, and how far along the palm that is).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from dataclasses import dataclass

import mujoco
import numpy as np
from hato_sim.tasks import WinePouring, make_task

from hato import rig
from hato.robot import ability_hand
from hato_sim import scene

SIDE = "right"
# Hand frame in the world: lateral axis (x) down, so index and thumb are on top; palm normal (y)
# along +x; fingers (z) along -y. A standing object's axis then runs across the palm, as in a
# side wrap of a bottle.
HAND_R = np.column_stack([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass
class GraspResult:
    pushed_mm: float  # how far the closing hand pushed the object across the support
    rise_mm: float  # how far the object rose while the hand rose LIFT_M (or tilted)
    slip_mm: float  # object displacement relative to the hand over the hold
    tilt_slip_deg: float  # object rotation relative to the hand over the hold
    forces: dict[str, float]  # normal force (N) per hand geom on the object at the end

    @property
    def held(self) -> bool:
        return self.rise_mm > 0.8 * LIFT_M * 1000 and self.slip_mm < 10.0


LIFT_M = 0.12


def build(task: str = "wine_pouring", support_z: float = 0.9,
          thumb: str = ability_hand.RIG_THUMB) -> mujoco.MjModel:
    """The hand (its ``thumb`` model, hato.robot.ability_hand.THUMB_MODELS) on a body welded to a
    mocap body, the task's objects, and a support whose top is ``support_z``."""
    t = make_task(task)
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, HAND_R.ravel())
    hand = ability_hand.hand_mjcf_body(SIDE, gravcomp=True, thumb=thumb)
    quat = " ".join(f"{v:.8g}" for v in q)
    xml = f"""<mujoco model="grasp_probe">
<compiler angle="radian" autolimits="true"/>
<option timestep="{scene.TIMESTEP}" integrator="implicitfast" solver="Newton" iterations="20"
        ls_iterations="8" cone="pyramidal"/>
<default><geom solref="0.004 1" solimp="0.95 0.99 0.001" friction="1 0.01 0.001"/></default>
<worldbody>
  <geom name="support" type="box" pos="0 0 {support_z - 0.01}" size="0.3 0.3 0.01" contype="1"
        conaffinity="3"/>
  <body name="mount" mocap="true" pos="0 0 {support_z + 0.1}" quat="{quat}"/>
  <body name="carrier" pos="0 0 {support_z + 0.1}" quat="{quat}" gravcomp="1">
    <freejoint name="carrier_free"/>
    <inertial pos="0 0 0" mass="2" diaginertia="0.01 0.01 0.01"/>
    {hand}
  </body>
  {t.mjcf()}
</worldbody>
<equality>{ability_hand.hand_equalities(SIDE)}
  <weld name="carry" body1="mount" body2="carrier" solref="0.002 1"/></equality>
<actuator>{scene._hand_actuators(SIDE)}</actuator>
</mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def hand_targets(grip: float, flexor: float, rotator: float) -> np.ndarray:
    """Sim joint targets for normalised grip and thumb commands (the teleop's 0..1)."""
    norm = np.array([grip] * 4 + [flexor, rotator])
    return ability_hand.hardware_rad_to_sim(np.deg2rad(rig.hand_norm_to_deg(norm)))


def _body_pose(d: mujoco.MjData, b: int) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = d.xmat[b].reshape(3, 3)
    t[:3, 3] = d.xpos[b]
    return t


def put_hand(m: mujoco.MjModel, d: mujoco.MjData, pos) -> None:
    """Place the hand at ``pos``: the mocap target and the welded carrier, so nothing jumps.

    The hand rides on a free body welded to the mocap body, not on the mocap body itself: a mocap
    body has no velocity in the solver, so friction would not drag a held object along with it.
    """
    d.mocap_pos[0] = pos
    a = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "carrier_free")]
    d.qpos[a:a + 3] = pos
    d.qpos[a + 3:a + 7] = d.mocap_quat[0]


def trial(m: mujoco.MjModel, palm_gap: float, along: float, height: float, flexor: float,
          rotator: float, tilt_deg: float = 0.0, obj: str = "bottle", radius: float = 0.038,
          support_z: float = 0.9, grip: float = 1.0, together: bool = False,
          preshaped: bool = False, floating: bool = False, approach: float = 0.0) -> GraspResult:
    """One grasp: the object's axis ``palm_gap`` in front of the palm pad and ``along`` the
    fingers from the hand origin, the hand ``height`` above the object's base; thumb to
    (flexor, rotator), fingers to full grip, then lift LIFT_M (and tilt ``tilt_deg`` about the
    finger direction, as a pour would). ``floating``: gravity is off while the hand closes, so
    the object cannot be tipped or shoved off by a closing hand (the hand closed around it, then
    gravity on: does it hold?)."""
    t = make_task("wine_pouring")
    d = mujoco.MjData(m)
    axis_in_hand = np.array([0.0, ability_hand.PALM_PAD_Y + radius + palm_gap, along])
    c = HAND_R @ axis_in_hand  # the object's axis, world x and y (the hand stands at 0, 0)
    at = np.array([0.0, 0.0, support_z + height])
    palm_normal = HAND_R[:, 1]
    put_hand(m, d, at - approach * palm_normal)
    state = t.initial_state(np.random.default_rng(0), "default")
    shift = np.array([c[0], c[1], support_z + 1e-4]) - state[obj][:3]
    for name, qpos in state.items():
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{name}_free")
        a = m.jnt_qposadr[j]
        d.qpos[a:a + 7] = qpos
        if name == obj or name.startswith("bead") and obj == "bottle":
            d.qpos[a:a + 3] += shift
        else:  # the other object out of the way
            d.qpos[a:a + 3] = [0.25, 0.25, support_z + 1e-4]
    acts = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{n}_pos")
            for n in rig.hand_joint_names(SIDE)]
    ob = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, obj)
    hb = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{SIDE}_hand")
    ja = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{obj}_free")]
    open_ = hand_targets(0.0, 0.0, 0.0)
    closed = hand_targets(grip, flexor, rotator)
    thumb = open_ if together else hand_targets(0.0, flexor, rotator)
    post = hand_targets(0.0, 0.0, rotator) if approach > 0 else thumb
    if preshaped or approach > 0:  # the thumb was aimed on the way in: it stands where sent
        qa = [m.jnt_qposadr[m.actuator_trnid[a, 0]] for a in acts]
        d.qpos[qa[4:]] = post[4:]
        d.ctrl[acts] = post
    mujoco.mj_forward(m, d)
    dt = m.opt.timestep
    for _ in range(int(0.2 / dt)):  # the beads settle
        mujoco.mj_step(m, d)
    n_in = int(0.8 / dt) if approach > 0 else 0
    for k in range(n_in):  # in along the palm normal, the thumb standing out as a post
        s = min(1.0, k / (0.9 * n_in))
        d.mocap_pos[0] = at - approach * (1.0 - s * s * (3 - 2 * s)) * palm_normal
        mujoco.mj_step(m, d)
    start = d.qpos[ja:ja + 3].copy()
    gravity = m.opt.gravity.copy()
    if floating:
        m.opt.gravity[:] = 0.0
    if preshaped or approach > 0:  # the thumb phase starts where the thumb already stands
        open_ = post
    try:
        return _close_and_move(m, d, acts, open_, thumb, closed, ja, ob, hb, start, tilt_deg)
    finally:
        m.opt.gravity[:] = gravity


def _close_and_move(m, d, acts, open_, thumb, closed, ja, ob, hb, start, tilt_deg) -> GraspResult:
    dt = m.opt.timestep
    n_thumb, n_close = int(0.6 / dt), int(0.6 / dt)
    for k in range(n_thumb + n_close + int(0.2 / dt)):
        if k < n_thumb:
            d.ctrl[acts] = open_ + (k / n_thumb) * (thumb - open_)
        else:
            d.ctrl[acts] = thumb + min(1.0, (k - n_thumb) / n_close) * (closed - thumb)
        mujoco.mj_step(m, d)
    closed_at = d.qpos[ja:ja + 3].copy()
    m.opt.gravity[:] = (0.0, 0.0, -9.81)
    rel0 = np.linalg.inv(_body_pose(d, hb)) @ _body_pose(d, ob)
    q0 = d.mocap_quat[0].copy()
    z0 = float(d.mocap_pos[0][2])
    n_move, n_hold = int(1.5 / dt), int(1.5 / dt)
    for k in range(n_move + n_hold):
        s = min(1.0, k / n_move)
        s = s * s * (3 - 2 * s)
        d.mocap_pos[0][2] = z0 + LIFT_M * s
        a = math.radians(tilt_deg) * s  # about the finger direction (world -y)
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, np.array([math.cos(a / 2), 0.0, -math.sin(a / 2), 0.0]), q0)
        d.mocap_quat[0] = q
        mujoco.mj_step(m, d)
    rel1 = np.linalg.inv(_body_pose(d, hb)) @ _body_pose(d, ob)
    dr = rel1[:3, :3] @ rel0[:3, :3].T
    ang = math.degrees(math.acos(min(1.0, max(-1.0, (np.trace(dr) - 1) / 2))))
    forces: dict[str, float] = {}
    for i in range(d.ncon):
        con = d.contact[i]
        b1, b2 = m.geom_bodyid[con.geom1], m.geom_bodyid[con.geom2]
        if (b1 == ob) == (b2 == ob):
            continue
        g = con.geom2 if b1 == ob else con.geom1
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if name.startswith(SIDE):
            f = np.zeros(6)
            mujoco.mj_contactForce(m, d, i, f)
            key = name[len(SIDE) + 1:]
            forces[key] = round(forces.get(key, 0.0) + float(f[0]), 2)
    return GraspResult(
        pushed_mm=1000 * float(np.linalg.norm((closed_at - start)[:2])),
        rise_mm=1000 * float(d.qpos[ja + 2] - closed_at[2]),
        slip_mm=1000 * float(np.linalg.norm(rel1[:3, 3] - rel0[:3, 3])),
        tilt_slip_deg=ang, forces=forces)


def thumb_reach(m: mujoco.MjModel, n: int = 21) -> tuple[float, float]:
    """How far the thumb's pad end gets in front of the palm pad over the palm (mm), and how far
    along the palm from the flange it is then (mm): the most over an n x n grid of thumb
    commands. A thumb that is to close a grasp round a 7.6 cm bottle against the palm must get
    past its far side, 76 mm out."""
    d = mujoco.MjData(m)
    hb = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{SIDE}_hand")
    tip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{SIDE}_thumb_touch4")  # last row
    qa = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)]
          for j in rig.hand_joint_names(SIDE)]
    best = (-1.0, 0.0)
    for fl, ro in itertools.product(np.linspace(0.0, 1.0, n), repeat=2):
        d.qpos[qa] = hand_targets(0.0, fl, ro)
        mujoco.mj_kinematics(m, d)
        p = d.xmat[hb].reshape(3, 3).T @ (d.site_xpos[tip] - d.xpos[hb])
        if abs(p[0]) < ability_hand.PALM_HALF[0]:
            best = max(best, (1000 * (p[1] - ability_hand.PALM_PAD_Y), 1000 * p[2]))
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a smaller grid")
    ap.add_argument("--thumb", choices=ability_hand.THUMB_MODELS, default=ability_hand.RIG_THUMB,
                    help="the thumb model: Psyonic's chain (psyonic, the rig's) or the earlier, "
                         "shorter one (ability)")
    args = ap.parse_args()
    m = build(thumb=args.thumb)
    reach, reach_z = thumb_reach(m)
    print(f"thumb reach: {reach:.1f} mm in front of the palm pad, {reach_z:.1f} mm along the palm",
          flush=True)
    t = WinePouring()
    body_r = t.BOTTLE_R + 0.004  # wall outside radius
    neck_r = t.NECK_R + 0.004
    gaps = (0.005, 0.015) if args.quick else (0.005, 0.013, 0.023)
    alongs = (0.09, 0.12) if args.quick else (0.07, 0.09, 0.11, 0.13)
    thumbs = (0.0, 1.0) if args.quick else (0.0, 0.5, 1.0)
    body = []
    for gap, along, fl, ro in itertools.product(gaps, alongs, thumbs, thumbs):
        r = trial(m, gap, along, 0.085, fl, ro, radius=body_r)
        body.append(r)
        print(f"body gap={gap:.3f} along={along:.2f} thumb=({fl:.1f},{ro:.1f}): pushed "
              f"{r.pushed_mm:.0f} mm, rose {r.rise_mm:.0f} mm, held={r.held} {r.forces}",
              flush=True)
    # The thumb aimed first and standing out of the palm as a post on the wrist side, the bottle
    # between it and the fingers, the fingers closed part way (so the thumb is not overpowered).
    posts = itertools.product((0.004, 0.009), (0.11, 0.13) if args.quick else (0.11, 0.12, 0.13),
                              (0.75, 1.0), (0.0, 0.25), (0.5, 1.0) if args.quick else (0.5, 0.7, 1.0))
    for gap, along, fl, ro, grip in posts:
        r = trial(m, gap, along, 0.085, fl, ro, radius=body_r, grip=grip, preshaped=True)
        body.append(r)
        print(f"body, thumb post gap={gap:.3f} along={along:.2f} thumb=({fl:.2f},{ro:.2f}) "
              f"grip={grip:.1f}: pushed {r.pushed_mm:.0f} mm, rose {r.rise_mm:.0f} mm, "
              f"held={r.held} {r.forces}", flush=True)
    # Closed with gravity off (nothing can be tipped or shoved away), then gravity on and lift.
    floating = []
    for along, fl, ro in itertools.product((0.09, 0.11, 0.13), (0.5, 1.0), (0.4, 0.8)):
        r = trial(m, 0.005, along, 0.085, fl, ro, radius=body_r, floating=True)
        floating.append(r)
        print(f"body, closed floating along={along:.2f} thumb=({fl:.1f},{ro:.1f}): pushed "
              f"{r.pushed_mm:.0f} mm, rose {r.rise_mm:.0f} mm, held={r.held} {r.forces}",
              flush=True)
    neck_h = t.BOTTLE_H + ability_hand.PALM_HALF[0] + 0.004  # the palm clear of the shoulder
    neck, tilted = [], []
    for (fl, ro), float_ in itertools.product(((0.6, 0.4), (0.8, 0.6)), (False, True)):
        r = trial(m, 0.0045, 0.125, neck_h, fl, ro, radius=neck_r, floating=float_)
        neck.append(r)
        r2 = trial(m, 0.0045, 0.125, neck_h, fl, ro, radius=neck_r, tilt_deg=-120,
                   floating=float_)
        tilted.append(r2)
        print(f"neck thumb=({fl},{ro}) floating={float_}: rose {r.rise_mm:.0f} mm held={r.held}; tilted 120 deg: "
              f"slipped {r2.slip_mm:.0f} mm / {r2.tilt_slip_deg:.0f} deg held={r2.held}",
              flush=True)
    # Opposed: the thumb stands out of the palm as a post on the wrist side while the hand comes
    # in along the palm normal (the bottle between the post and the open fingers), then flexes
    # over the far side and the fingers close; lifted, then lifted while tilting 120 degrees
    # either way about the finger direction, as a pour does: +120 turns the palm up (the bottle
    # comes to lie in the hand), -120 turns it down (the bottle hangs from the grasp).
    opposed, palm_up, palm_down = [], [], []
    for along, ro, fl in itertools.product((0.125, 0.135, 0.145), (0.85, 1.0),
                                           (0.4, 0.7) if args.quick else (0.4, 0.55, 0.7)):
        r = trial(m, 0.005, along, 0.07, fl, ro, radius=body_r, approach=0.09)
        opposed.append(r)
        up, down = (trial(m, 0.005, along, 0.07, fl, ro, radius=body_r, approach=0.09,
                          tilt_deg=a) for a in (120.0, -120.0))
        palm_up.append(up.held)
        palm_down.append(down.held)
        print(f"body, opposed along={along:.3f} thumb=({fl:.2f},{ro:.2f}): rose {r.rise_mm:.0f} "
              f"mm, held={r.held}; tilted palm up: slipped {up.slip_mm:.0f} mm "
              f"{up.tilt_slip_deg:.0f} deg held={up.held}; palm down: slipped {down.slip_mm:.0f} "
              f"mm {down.tilt_slip_deg:.0f} deg held={down.held} {r.forces}", flush=True)
    print(json.dumps({
        "body_trials": len(body), "body_lifted": sum(r.held for r in body),
        "body_best_rise_mm": round(max(r.rise_mm for r in body), 1),
        "body_floating_trials": len(floating), "body_floating_lifted": sum(r.held for r in floating),
        "neck_lifted": sum(r.held for r in neck), "neck_tilted_held": sum(r.held for r in tilted),
        "thumb": args.thumb, "finger_torque_nm": ability_hand.FINGER_TORQUE, "thumb_torque_nm": ability_hand.THUMB_TORQUE,
        "opposed_trials": len(opposed), "opposed_lifted": sum(r.held for r in opposed),
        "opposed_palm_up_held": sum(palm_up), "opposed_palm_down_held": sum(palm_down),
        "thumb_reach_mm": round(reach, 1), "thumb_reach_along_mm": round(reach_z, 1),
    }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
