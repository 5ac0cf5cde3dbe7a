"""Psyonic Ability Hand in primitive geometry, and the mapping between hardware and sim joints.

Hand frame (the body ``{side}_hand``): z runs from the wrist to the finger tips, +y is the palm
normal (the side the fingers curl towards), x is lateral. The left hand is the mirror image of the
right one in x: the thumb sits on +x for the left hand and on -x for the right.

Each finger has an actuated MCP joint and a passive PIP joint tied to it by the four-bar coupling
(an equality constraint in the scene); the thumb has a rotator and a flexor, on one of two
kinematic chains (THUMB_MODELS: Psyonic's, or an earlier shorter one). Six touch sites cover
each finger tip in the hardware order.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from hato import rig
from hato.robot.ur5e import ROBOT_CONAFFINITY, ROBOT_CONTYPE

# Finger layout: (lateral offset from the palm centre, proximal length, distal length) in metres.
_FINGERS = {
    "index": (0.0285, 0.040, 0.036),
    "middle": (0.0095, 0.043, 0.038),
    "ring": (-0.0095, 0.040, 0.036),
    "pinky": (-0.0285, 0.034, 0.031),
}
PALM_HALF = (0.042, 0.017, 0.045)  # half extents of the palm box (x, y, z)
PALM_Z0 = 0.025  # the palm box starts this far from the flange (wrist adapter)
PALM_PAD_Y = PALM_HALF[1] + 0.003  # the palm pad's surface (hand y): what a grasp presses on
FINGER_RADIUS = 0.0085
THUMB_RADIUS = 0.0095
THUMB_LENGTHS = (0.045, 0.040)  # metacarpal (rotator to flexor), phalanx
# The thumb models: "psyonic", the real hand's (the chain below: it reaches round a 7.6 cm bottle
# and holds it, bench/bottle_grasp.py), and "ability", an earlier, shorter approximation
# (THUMB_LENGTHS from a flexor near the wrist) that cannot lift the wine bottle. The sim takes
# either (its ``thumb`` parameter). The default is still "ability": `make demo`'s handover
# policy, trained on the scripted demonstrations, reached 9/10 with it and 2-3/10 with Psyonic's
# (BENCHMARKS.md), so the default changes once a demo with Psyonic's thumb reaches its target.
THUMB_MODELS = ("ability", "psyonic")
RIG_THUMB = "ability"
# Psyonic's thumb chain, from Psyonic's MJCF of the right Ability Hand, moved so that its finger MCP
# line is ours (+1.55 cm in y, +1.6 cm in z): the rotator's frame in the hand frame (position,
# quaternion w x y z; the rotator turns about its z), the flexor's frame in the rotator's (3.1 cm
# of metacarpal; the flexor turns about its z), and the pad's end in the flexor's frame (a 7 cm
# phalanx, curved towards the flexing side, +y). The left hand mirrors it in x.
THUMB_ROTATOR = ((-0.0240477, 0.0193813, 0.0483296),
                 (-0.0947972, 0.0440301, -0.00419696, 0.994514))
THUMB_FLEXOR = ((0.0278284, 0.0, 0.0147507), (0.608761, 0.793353, 0.0, 0.0))
THUMB_TIP = (0.066, 0.025, 0.005)
HAND_MASS = {"palm": 0.35, "proximal": 0.015, "distal": 0.012, "thumb_base": 0.03,
             "thumb": 0.02}
# Actuators: position servos with torque limits like the hand's finger motors. The thumb servo
# reaches its stall torque (about 12 N at the tip) within about 11 degrees of error, like the
# hand's stiff position loop: a softer one lets fingers closing on an object shove the thumb aside.
FINGER_KP, FINGER_TORQUE = 1.2, 0.8
THUMB_KP, THUMB_TORQUE = 5.0, 1.0
FINGER_ARMATURE, FINGER_DAMPING = 0.002, 0.05
# Touch sites: 3 rows along the finger pad (towards the tip) x 2 columns.
TOUCH_ROWS = (0.35, 0.62, 0.90)  # fractions of the distal length
TOUCH_COLS = (-0.0045, 0.0045)

_SKIN = "0.12 0.12 0.13 1"
_SHELL = "0.85 0.85 0.87 1"
_PAD = "0.30 0.30 0.32 1"


def sim_joint_ranges() -> dict[str, tuple[float, float]]:
    """Range (rad) of each actuated sim joint, in hato.rig hand joint order."""
    return {
        "index": rig.SIM_MCP_RANGE,
        "middle": rig.SIM_MCP_RANGE,
        "ring": rig.SIM_MCP_RANGE,
        "pinky": rig.SIM_MCP_RANGE,
        "thumb_flexor": rig.SIM_THUMB_FLEXOR_RANGE,
        "thumb_rotator": rig.SIM_THUMB_ROTATOR_RANGE,
    }


def pip_sim_range() -> tuple[float, float]:
    """PIP joint range: Psyonic's, widened at the bottom to the coupling's value at MCP = 0.

    The published PIP lower limit (0.766) is slightly above the coupling's output for an open
    finger (0.723); a hard limit there would fight the equality constraint.
    """
    return (min(rig.SIM_PIP_RANGE[0], float(rig.pip_from_mcp(rig.SIM_MCP_RANGE[0]))),
            rig.SIM_PIP_RANGE[1])


# Hardware (degrees, rotator positive) <-> sim joint (radians) maps. The hardware range
# [0, HAND_UPPER_DEG] spans each sim joint's full range linearly, so a normalised command means the
# same fraction of travel on both; the rotator's sign flips (its sim axis turns the other way).
_UPPER = np.asarray(rig.HAND_UPPER_DEG, dtype=float)


@functools.cache
def _sim_span() -> tuple[np.ndarray, np.ndarray]:
    r = sim_joint_ranges()
    lo = np.array([r[j][0] for j in rig.HAND_JOINTS])
    hi = np.array([r[j][1] for j in rig.HAND_JOINTS])
    # The rotator's hardware 0 is the sim's 0 (upper end); hardware max is the sim's lower end.
    start = lo.copy()
    end = hi.copy()
    start[5], end[5] = hi[5], lo[5]
    return start, end


def hardware_rad_to_sim(hw_rad: np.ndarray) -> np.ndarray:
    """Hand joint values in hardware-convention radians (deg2rad of the hardware degrees) to sim."""
    hw_rad = np.asarray(hw_rad, dtype=float)
    frac = np.clip(np.rad2deg(hw_rad) / _UPPER, 0.0, 1.0)
    start, end = _sim_span()
    return start + frac * (end - start)


def sim_to_hardware_rad(sim: np.ndarray) -> np.ndarray:
    """Sim joint values to hardware-convention radians (what the real hand driver would report)."""
    sim = np.asarray(sim, dtype=float)
    start, end = _sim_span()
    frac = (sim - start) / (end - start)
    return np.deg2rad(frac * _UPPER)


def sim_to_hardware_rate(sim_rate: np.ndarray) -> np.ndarray:
    """Sim joint velocities (rad/s) to hardware-convention rad/s (the same linear map's slope)."""
    start, end = _sim_span()
    return np.asarray(sim_rate, dtype=float) * np.deg2rad(_UPPER) / (end - start)


def _fmt(v) -> str:
    return " ".join(f"{float(x):.8g}" for x in np.ravel(v))


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _quat_from_z(z_axis, x_hint) -> np.ndarray:
    """Quaternion (w, x, y, z) of a frame whose z axis is ``z_axis`` and x near ``x_hint``."""
    z = _unit(z_axis)
    x = np.asarray(x_hint, dtype=float)
    x = _unit(x - z * (x @ z))
    y = np.cross(z, x)
    R = np.column_stack([x, y, z])
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2.0
    if w > 1e-6:
        return np.array([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w),
                         (R[1, 0] - R[0, 1]) / (4 * w)])
    # 180 degree rotation: pick the largest diagonal
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k]) * 2.0
    q = np.zeros(4)
    q[0] = (R[k, j] - R[j, k]) / s
    q[1 + i] = s / 4.0
    q[1 + j] = (R[j, i] + R[i, j]) / s
    q[1 + k] = (R[k, i] + R[i, k]) / s
    return q


def _geom(name: str, rest: str, rgba: str = _SHELL, extra: str = "") -> str:
    return (f'<geom name="{name}" {rest} rgba="{rgba}" contype="{ROBOT_CONTYPE}" '
            f'conaffinity="{ROBOT_CONAFFINITY}" {extra}/>')


def _rod_inertial(mass: float, length: float, radius: float) -> str:
    it = mass * (3 * radius * radius + length * length) / 12.0
    ia = 0.5 * mass * radius * radius
    return (f'<inertial pos="0 0 {length / 2:.6g}" mass="{mass:.6g}" '
            f'diaginertia="{it:.6g} {it:.6g} {ia:.6g}"/>')


_TIP_FRICTION = 'friction="1.2 0.02 0.001" condim="4"'


def _touch_sites(side: str, finger: str, length: float, radius: float, pad: str = "y") -> list[str]:
    """Six touch sites on the pad (+y, or +x for the thumb) and tip of a distal segment."""
    out = []
    k = 0
    for row in TOUCH_ROWS:
        for col in TOUCH_COLS:
            z = row * length
            # The last row wraps the tip, so make those sites reach past the end cap.
            hz = 0.006 if row < TOUCH_ROWS[-1] else 0.012
            off, half = radius * 0.55, radius * 0.75
            if pad == "y":
                pos, size = f"{col:.5g} {off:.5g} {z:.5g}", f"0.0048 {half:.5g} {hz:.5g}"
            else:
                pos, size = f"{off:.5g} {col:.5g} {z:.5g}", f"{half:.5g} 0.0048 {hz:.5g}"
            out.append(
                f'<site name="{side}_{finger}_touch{k}" type="box" pos="{pos}" size="{size}" '
                f'rgba="0.9 0.3 0.2 0.0" group="4"/>'
            )
            k += 1
    return out


def _finger(side: str, finger: str, mirror: float, gc: str) -> str:
    x, lp, ld = _FINGERS[finger]
    x *= mirror
    z0 = PALM_Z0 + 2 * PALM_HALF[2]
    r = FINGER_RADIUS
    lo, hi = sim_joint_ranges()[finger]
    plo, phi = pip_sim_range()
    # At PIP = coupling(0) the distal segment is straight: ref puts the model's zero geometry
    # there, so the equality constraint is y - ref = slope * x.
    pip_ref = float(rig.pip_from_mcp(0.0))
    return "\n".join([
        f'<body name="{side}_{finger}_proximal" pos="{x:.5g} 0.004 {z0:.5g}"{gc}>',
        f'<joint name="{side}_hand_{finger}" type="hinge" axis="-1 0 0" limited="true" '
        f'range="{lo:.6g} {hi:.6g}" armature="{FINGER_ARMATURE}" damping="{FINGER_DAMPING}"/>',
        _rod_inertial(HAND_MASS["proximal"], lp, r),
        _geom(f"{side}_{finger}_proximal_geom",
              f'type="capsule" fromto="0 0 0 0 0 {lp:.5g}" size="{r:.5g}"', _SHELL),
        f'<body name="{side}_{finger}_distal" pos="0 0 {lp:.5g}"{gc}>',
        f'<joint name="{side}_hand_{finger}_pip" type="hinge" axis="-1 0 0" limited="true" '
        f'range="{plo:.6g} {phi:.6g}" ref="{pip_ref:.10g}" armature="{FINGER_ARMATURE / 2}" '
        f'damping="{FINGER_DAMPING / 2}"/>',
        _rod_inertial(HAND_MASS["distal"], ld, r),
        _geom(f"{side}_{finger}_tip",
              f'type="capsule" fromto="0 0 0.004 0 0 {ld - r:.5g}" size="{r:.5g}"', _PAD,
              _TIP_FRICTION),
        *_touch_sites(side, finger, ld, r),
        "</body>",
        "</body>",
    ])


def _mirrored(side: str, pos, quat) -> tuple[np.ndarray, np.ndarray]:
    """A right-hand frame (position, quaternion) as the left hand has it (mirrored in x)."""
    pos, quat = np.asarray(pos, dtype=float), np.asarray(quat, dtype=float)
    if side == "right":
        return pos, quat
    # Mirror M = diag(-1, 1, 1): the frame M R M, i.e. quaternion (w, x, -y, -z).
    return pos * [-1.0, 1.0, 1.0], quat * [1.0, 1.0, -1.0, -1.0]


def _psyonic_thumb(side: str, gc: str) -> str:
    """Psyonic's thumb: a rotator about the palm's long axis, then a flexor at the end of its
    metacarpal.

    The chain is Psyonic's (THUMB_ROTATOR, THUMB_FLEXOR, THUMB_TIP). At rotator 0 the thumb lies
    in the palm plane pointing out; negative sim rotator angles swing it in front of the palm
    (opposition), and the flexor then bends its pad towards the fingers.
    """
    rot_pos, rot_quat = _mirrored(side, *THUMB_ROTATOR)
    flex_pos, flex_quat = _mirrored(side, *THUMB_FLEXOR)
    # The phalanx: a straight part along the link's x, then a pad segment bent towards +y of
    # the link (the side the flexor closes to), ending at the pad's tip. Built for the right
    # hand, then mirrored.
    tip = np.asarray(THUMB_TIP, dtype=float)
    knee = np.array([0.036, 0.006, 0.002])
    r = THUMB_RADIUS
    u = _unit(tip - knee)
    pad_len = float(np.linalg.norm(tip - knee))
    m = np.array([-1.0 if side == "left" else 1.0, 1.0, 1.0])  # the mirror, as a scale
    # The pad segment's frame: z along it, x towards the pad (a proper frame on either hand).
    q_pad = _quat_from_z(m * u, m * [-u[1], u[0], 0.0])
    root, knee = m * [0.008, 0.0, 0.0], m * knee
    rlo, rhi = sim_joint_ranges()["thumb_rotator"]
    flo, fhi = sim_joint_ranges()["thumb_flexor"]
    axis = "0 0 1" if side == "right" else "0 0 -1"
    return "\n".join([
        f'<body name="{side}_thumb_base" pos="{_fmt(rot_pos)}" quat="{_fmt(rot_quat)}"{gc}>',
        f'<joint name="{side}_hand_thumb_rotator" type="hinge" axis="{axis}" '
        f'limited="true" range="{rlo:.6g} {rhi:.6g}" armature="{FINGER_ARMATURE}" '
        f'damping="{FINGER_DAMPING}"/>',
        f'<inertial pos="{_fmt(flex_pos / 2)}" mass="{HAND_MASS["thumb_base"]}" '
        'diaginertia="4e-6 4e-6 4e-6"/>',
        _geom(f"{side}_thumb_metacarpal", f'type="capsule" fromto="0 0 0 {_fmt(flex_pos)}" '
              f'size="{r:.5g}"', _SKIN),
        f'<body name="{side}_thumb_proximal" pos="{_fmt(flex_pos)}" quat="{_fmt(flex_quat)}"{gc}>',
        f'<joint name="{side}_hand_thumb_flexor" type="hinge" axis="{axis}" '
        f'limited="true" range="{flo:.6g} {fhi:.6g}" armature="{FINGER_ARMATURE}" '
        f'damping="{FINGER_DAMPING}"/>',
        f'<inertial pos="{_fmt(knee / 2)}" mass="{HAND_MASS["thumb"]}" '
        'diaginertia="1e-5 1e-5 2e-6"/>',
        _geom(f"{side}_thumb_proximal_geom",
              f'type="capsule" fromto="{_fmt(root)} {_fmt(knee)}" size="{r:.5g}"', _SHELL),
        f'<body name="{side}_thumb_distal" pos="{_fmt(knee)}" quat="{_fmt(q_pad)}"{gc}>',
        _rod_inertial(HAND_MASS["distal"], pad_len, r),
        _geom(f"{side}_thumb_tip",
              f'type="capsule" fromto="0 0 0 0 0 {pad_len - r:.5g}" size="{r:.5g}"', _PAD,
              _TIP_FRICTION),
        *_touch_sites(side, "thumb", pad_len, r, pad="x"),
        "</body>",
        "</body>",
        "</body>",
    ])


def _thumb(side: str, mirror: float, gc: str) -> str:
    """Thumb: a rotator about the palm's long axis, then a flexor at its base.

    At rotator 0 the thumb lies in the palm plane pointing out and up; negative sim rotator
    angles swing it across the palm into opposition, the flexor bends it towards the palm side.
    """
    s = mirror  # +1 left (thumb on +x), -1 right
    base = np.array([s * (PALM_HALF[0] - 0.004), 0.010, PALM_Z0 + 0.028])
    d = _unit([s * 0.6, 0.0, 0.8])  # thumb direction at rotator 0 (in the palm plane)
    # Thumb link frame: z along the thumb, x towards the palm side (+y of the hand), so flexing is
    # a rotation about +y of the link (z moves towards +x).
    q = _quat_from_z(d, [0.0, 1.0, 0.0])
    rlo, rhi = sim_joint_ranges()["thumb_rotator"]
    flo, fhi = sim_joint_ranges()["thumb_flexor"]
    l1, l2 = THUMB_LENGTHS
    bend = 0.35  # fixed bend of the tip segment towards the pad
    bq = [math.cos(bend / 2), 0.0, math.sin(bend / 2), 0.0]
    return "\n".join([
        f'<body name="{side}_thumb_base" pos="{_fmt(base)}"{gc}>',
        f'<joint name="{side}_hand_thumb_rotator" type="hinge" axis="0 0 {-s:.0f}" '
        f'limited="true" range="{rlo:.6g} {rhi:.6g}" armature="{FINGER_ARMATURE}" '
        f'damping="{FINGER_DAMPING}"/>',
        f'<inertial pos="0 0 0" mass="{HAND_MASS["thumb_base"]}" '
        'diaginertia="4e-6 4e-6 4e-6"/>',
        _geom(f"{side}_thumb_knuckle", f'type="sphere" size="{THUMB_RADIUS + 0.002:.5g}"',
              _SKIN),
        f'<body name="{side}_thumb_proximal" quat="{_fmt(q)}"{gc}>',
        f'<joint name="{side}_hand_thumb_flexor" type="hinge" axis="0 1 0" '
        f'limited="true" range="{flo:.6g} {fhi:.6g}" armature="{FINGER_ARMATURE}" '
        f'damping="{FINGER_DAMPING}"/>',
        _rod_inertial(HAND_MASS["thumb"], l1, THUMB_RADIUS),
        _geom(f"{side}_thumb_proximal_geom",
              f'type="capsule" fromto="0 0 0.008 0 0 {l1:.5g}" size="{THUMB_RADIUS:.5g}"',
              _SHELL),
        f'<body name="{side}_thumb_distal" pos="0 0 {l1:.5g}" quat="{_fmt(bq)}"{gc}>',
        _rod_inertial(HAND_MASS["distal"], l2, THUMB_RADIUS),
        _geom(f"{side}_thumb_tip",
              f'type="capsule" fromto="0 0 0.004 0 0 {l2 - THUMB_RADIUS:.5g}" '
              f'size="{THUMB_RADIUS:.5g}"', _PAD, _TIP_FRICTION),
        *_touch_sites(side, "thumb", l2, THUMB_RADIUS, pad="x"),
        "</body>",
        "</body>",
        "</body>",
    ])


def hand_mjcf_body(side: str, pos="0 0 0", quat="1 0 0 0", gravcomp: bool = True,
                   extra: str = "", thumb: str = RIG_THUMB) -> str:
    """MJCF ``<body name="{side}_hand">`` of one Ability Hand, to be placed on the arm flange.

    ``extra`` is MJCF inserted into the palm body (the scene adds the wrist camera there);
    ``thumb`` picks one of THUMB_MODELS.
    """
    rig.check_side(side)
    if thumb not in THUMB_MODELS:
        raise ValueError(f"thumb must be one of {THUMB_MODELS}, got {thumb!r}")
    mirror = 1.0 if side == "left" else -1.0
    gc = ' gravcomp="1"' if gravcomp else ""
    px, py, pz = PALM_HALF
    parts = [
        f'<body name="{side}_hand" pos="{pos}" quat="{quat}"{gc}>',
        f'<inertial pos="0 0 {PALM_Z0 + pz:.5g}" mass="{HAND_MASS["palm"]}" '
        'diaginertia="4e-4 5e-4 2.5e-4"/>',
        _geom(f"{side}_wrist_adapter", f'type="cylinder" fromto="0 0 0 0 0 {PALM_Z0:.4g}" '
              'size="0.033"', _SKIN),
        _geom(f"{side}_palm", f'type="box" pos="0 0 {PALM_Z0 + pz:.5g}" '
              f'size="{px} {py} {pz}"', _SHELL, 'friction="1.0 0.02 0.001" condim="4"'),
        _geom(f"{side}_palm_pad", f'type="box" pos="0 {py:.4g} {PALM_Z0 + pz + 0.006:.5g}" '
              f'size="{px - 0.004:.4g} {PALM_PAD_Y - py:.4g} {pz - 0.01:.4g}"', _SKIN,
              'friction="1.0 0.02 0.001" condim="4"'),
        f'<site name="{side}_palm_center" pos="0 {py:.4g} {PALM_Z0 + pz:.5g}" size="0.004"/>',
        f'<site name="{side}_grasp_center" pos="0 0.04 {PALM_Z0 + 2 * pz:.5g}" size="0.004"/>',
    ]
    for f in ("index", "middle", "ring", "pinky"):
        parts.append(_finger(side, f, mirror, gc))
    parts.append(_thumb(side, mirror, gc) if thumb == "ability" else _psyonic_thumb(side, gc))
    if extra:
        parts.append(extra)
    parts.append("</body>")
    return "\n".join(parts)


def hand_equalities(side: str) -> str:
    """The four-bar coupling of each finger: pip - ref = slope * mcp (MJCF equality elements)."""
    out = []
    for f in ("index", "middle", "ring", "pinky"):
        out.append(
            f'<joint name="{side}_{f}_coupling" joint1="{side}_hand_{f}_pip" '
            f'joint2="{side}_hand_{f}" polycoef="0 {rig.PIP_COUPLING_SLOPE:.10g} 0 0 0" '
            'solref="0.005 1" solimp="0.95 0.99 0.001"/>'
        )
    return "\n".join(out)


def touch_sensor_names(side: str) -> list[str]:
    """Touch sensor (and site) names of one hand in the hardware order (finger-major)."""
    return [f"{side}_{f}_touch{k}" for f in rig.FINGERS for k in range(rig.TOUCH_PER_FINGER)]
