"""UR5e kinematic and dynamic description, written from the published DH parameters.

The MJCF fragment produced here is the single source of truth: the MuJoCo scene embeds it and the
pinocchio model used by IK is parsed from the same text (:mod:`hato.robot.model`), so the two can
never drift apart. Each link body sits in DH frame ``i-1`` rotated by joint ``i`` about its z axis;
the next body is offset by ``Tz(d_i) Tx(a_i) Rx(alpha_i)``, which makes the joint zero identical to
UR's DH zero (a joint vector read from the real robot means the same pose here).
"""

from __future__ import annotations

import math

import numpy as np

from hato import rig

# Standard DH parameters of the UR5e (metres, radians).
DH_D = np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996])
DH_A = np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0])
DH_ALPHA = np.array([math.pi / 2.0, 0.0, 0.0, math.pi / 2.0, -math.pi / 2.0, 0.0])

# Link masses (kg) of the UR5e and the centre of mass of each link in its distal DH frame ``i``
# (the values Universal Robots publishes for dynamics).
LINK_MASS = np.array([3.761, 8.058, 2.846, 1.37, 1.3, 0.365])
LINK_COM_DH = np.array(
    [
        [0.0, -0.02561, 0.00193],
        [0.2125, 0.0, 0.11336],
        [0.15, 0.0, 0.0265],
        [0.0, -0.0018, 0.01634],
        [0.0, 0.0018, 0.01634],
        [0.0, 0.0, -0.001159],
    ]
)
# Rough link envelope (radius, length) used for the inertia of each link (solid cylinders).
_LINK_ENVELOPE = [(0.06, 0.15), (0.054, 0.50), (0.04, 0.45), (0.038, 0.12), (0.038, 0.12),
                  (0.032, 0.05)]
# Joint torque limits (Nm), reflected rotor inertia (kg m^2) and viscous damping (Nm s/rad).
JOINT_TORQUE_LIMIT = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])
JOINT_ARMATURE = np.array([0.4, 0.4, 0.25, 0.08, 0.08, 0.08])
JOINT_DAMPING = np.array([3.0, 3.0, 2.0, 0.6, 0.6, 0.6])

# Geom collision groups shared with the scene: arm/hand geoms touch the world, not each other.
ROBOT_CONTYPE = 2
ROBOT_CONAFFINITY = 1


def dh_transform(d: float, a: float, alpha: float, theta: float) -> np.ndarray:
    """Standard DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_fk(q: np.ndarray) -> np.ndarray:
    """Tool flange pose in the base frame from UR's standard DH (the reference formula)."""
    q = np.asarray(q, dtype=float)
    if q.shape != (6,):
        raise ValueError(f"UR5e FK needs 6 joint values, got shape {q.shape}")
    T = np.eye(4)
    for i in range(6):
        T = T @ dh_transform(DH_D[i], DH_A[i], DH_ALPHA[i], q[i])
    return T


def _fmt(v) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(v))


def _rx_quat(alpha: float) -> np.ndarray:
    return np.array([math.cos(alpha / 2.0), math.sin(alpha / 2.0), 0.0, 0.0])


def _rx(alpha: float) -> np.ndarray:
    c, s = math.cos(alpha), math.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _link_inertial(i: int) -> str:
    """Inertial element of link ``i`` expressed in its body (proximal, joint) frame."""
    offset = np.array([DH_A[i], 0.0, DH_D[i]])
    R = _rx(DH_ALPHA[i])
    com = offset + R @ LINK_COM_DH[i]
    r, length = _LINK_ENVELOPE[i]
    m = LINK_MASS[i]
    i_axial = 0.5 * m * r * r
    i_trans = m * (3.0 * r * r + length * length) / 12.0
    # Principal axis of the link body: along the link for the two long links, else joint z.
    if i in (1, 2):
        diag = np.array([i_axial, i_trans, i_trans])  # long axis along x
    else:
        diag = np.array([i_trans, i_trans, i_axial])
    return f'<inertial pos="{_fmt(com)}" mass="{m:.6g}" diaginertia="{_fmt(diag)}"/>'


def _geom(name: str, kind: str, rgba: str, **attrs: str) -> str:
    extra = " ".join(f'{k}="{v}"' for k, v in attrs.items())
    return (f'<geom name="{name}" type="{kind}" rgba="{rgba}" contype="{ROBOT_CONTYPE}" '
            f'conaffinity="{ROBOT_CONAFFINITY}" {extra}/>')


_BLUE = "0.45 0.62 0.80 1"
_GREY = "0.75 0.76 0.78 1"
_DARK = "0.25 0.26 0.28 1"


def _link_geoms(side: str, i: int) -> list[str]:
    """Primitive shapes of link ``i`` (in its body frame) approximating the UR5e's outline."""
    p = f"{side}_link{i + 1}"
    if i == 0:  # shoulder: vertical column up to the shoulder-lift axis, then its housing
        return [
            _geom(f"{p}_column", "cylinder", _BLUE, fromto="0 0 0.02 0 0 0.16", size="0.06"),
            _geom(f"{p}_housing", "cylinder", _BLUE, fromto="0 -0.07 0.1625 0 0.075 0.1625",
                  size="0.06"),
        ]
    if i == 1:  # upper arm, offset along the joint axis as on the real arm
        return [
            _geom(f"{p}_tube", "capsule", _GREY, fromto="-0.04 0 0.135 -0.39 0 0.135",
                  size="0.045"),
            _geom(f"{p}_elbow", "cylinder", _BLUE, fromto="-0.425 0 0.02 -0.425 0 0.17",
                  size="0.05"),
        ]
    if i == 2:  # forearm
        return [
            _geom(f"{p}_tube", "capsule", _GREY, fromto="-0.04 0 0.01 -0.36 0 0.01",
                  size="0.035"),
            _geom(f"{p}_wrist", "cylinder", _BLUE, fromto="-0.3922 0 -0.02 -0.3922 0 0.14",
                  size="0.04"),
        ]
    if i == 3:  # wrist 1 -> wrist 2 housing (axis along -y of this body)
        return [_geom(f"{p}_housing", "cylinder", _BLUE, fromto="0 0.04 0.1333 0 -0.05 0.1333",
                      size="0.04")]
    if i == 4:  # wrist 2 -> wrist 3 housing
        return [_geom(f"{p}_housing", "cylinder", _BLUE, fromto="0 -0.045 0.0997 0 0.06 0.0997",
                      size="0.038")]
    return [_geom(f"{p}_flange", "cylinder", _DARK, fromto="0 0 0.075 0 0 0.0996",
                  size="0.032")]


def arm_mjcf_body(side: str, tool_children: str = "", gravcomp: bool = False) -> str:
    """MJCF ``<body name="{side}_base_link">`` subtree of one UR5e, ending in ``{side}_tool0``.

    ``tool_children`` is MJCF inserted inside the flange body (the scene mounts the hand there);
    ``gravcomp`` turns on MuJoCo's gravity compensation of the links, as the UR controller does.
    The caller places the base (position and yaw) by wrapping or editing the outer body.
    """
    rig.check_side(side)
    names = rig.arm_joint_names(side)
    gc = ' gravcomp="1"' if gravcomp else ""
    out = [f'<body name="{side}_base_link">',
           '<inertial pos="0 0 0.03" mass="4.0" diaginertia="0.0072 0.0072 0.0068"/>',
           _geom(f"{side}_base_geom", "cylinder", _DARK, fromto="0 0 0 0 0 0.04", size="0.075")]
    pos, quat = "0 0 0", "1 0 0 0"  # link 1 sits in the base (DH frame 0)
    for i in range(6):
        out.append(f'<body name="{side}_link{i + 1}" pos="{pos}" quat="{quat}"{gc}>')
        out.append(
            f'<joint name="{names[i]}" type="hinge" axis="0 0 1" limited="true" '
            f'range="{rig.ARM_LOWER[i]:.10g} {rig.ARM_UPPER[i]:.10g}" '
            f'damping="{JOINT_DAMPING[i]:.6g}" armature="{JOINT_ARMATURE[i]:.6g}"/>'
        )
        out.append(_link_inertial(i))
        out.extend(_link_geoms(side, i))
        # The next body (or the flange) sits in DH frame i.
        pos = _fmt([DH_A[i], 0.0, DH_D[i]])
        quat = _fmt(_rx_quat(DH_ALPHA[i]))
    out.append(f'<body name="{side}_tool0" pos="{pos}" quat="{quat}"{gc}>')
    out.append('<inertial pos="0 0 0" mass="0.001" diaginertia="1e-7 1e-7 1e-7"/>')
    out.append(f'<site name="{side}_tool0_site" pos="0 0 0" size="0.005"/>')
    if tool_children:
        out.append(tool_children)
    out.append("</body>")  # tool0
    out.extend(["</body>"] * 6)  # links
    out.append("</body>")  # base
    return "\n".join(out)
