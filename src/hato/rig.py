"""The HATO rig in one place: sides, joint names and orders, ranges, reset poses and array layouts.

Every other module (simulation, drivers, teleop, dataset, policy) takes joint orders, limits and
vector layouts from here, so that a 24-D action means the same thing everywhere.
"""

from __future__ import annotations

import math

import numpy as np

SIDES: tuple[str, str] = ("left", "right")

# --- UR5e arms -------------------------------------------------------------------------------
ARM_JOINTS: tuple[str, ...] = (
    "shoulder_pan",
    "shoulder_lift",
    "elbow",
    "wrist_1",
    "wrist_2",
    "wrist_3",
)
ARM_DOF = len(ARM_JOINTS)
# Every UR5e joint turns +-360 degrees.
ARM_LOWER = np.full(ARM_DOF, -2.0 * math.pi)
ARM_UPPER = np.full(ARM_DOF, 2.0 * math.pi)
# UR5e rated joint speed: 180 deg/s on every joint.
ARM_MAX_VELOCITY = np.full(ARM_DOF, math.pi)

# Reset poses used by the authors before teleop (degrees).
ARM_RESET_DEG = {
    "left": np.array([-80.0, -140.0, -80.0, -85.0, -10.0, 80.0]),
    "right": np.array([-270.0, -30.0, 70.0, -85.0, 10.0, 0.0]),
}

# Arm mounting in the common (world) frame: bases side by side, each yawed 45 degrees toward the
# other (left counter-clockwise, right clockwise, FACTS section 2), over the table.
# The world frame has z up from the floor; the authors' reset poses (below) reach along -y of both
# bases, so with these yaws the robot faces world -y and the left arm stands on +x. The bases sit
# 15 cm above the table top (0.75 m), which puts both hands above the table at the reset poses.
ARM_BASE_YAW = {"left": math.pi / 4.0, "right": -math.pi / 4.0}
ARM_BASE_XYZ = {"left": np.array([0.22, 0.0, 0.90]), "right": np.array([-0.22, 0.0, 0.90])}


def arm_base_pose(side: str) -> np.ndarray:
    """4x4 pose of an arm base in the world frame."""
    c, s = math.cos(ARM_BASE_YAW[side]), math.sin(ARM_BASE_YAW[side])
    t = np.eye(4)
    t[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    t[:3, 3] = ARM_BASE_XYZ[side]
    return t


# Hand mounting on the flange, a turn about the flange's z: the palm normal (+y of the hand) is
# the flange's +y on the left arm and its +x on the right one, which puts both palms down at the
# authors' reset poses. The scene, the scripted operator and every tool use this one transform.
HAND_MOUNT_YAW = {"left": 0.0, "right": -math.pi / 2.0}


def hand_mount(side: str) -> np.ndarray:
    """4x4 pose of the hand frame (body ``{side}_hand``) in the flange (tool0) frame."""
    c, s = math.cos(HAND_MOUNT_YAW[side]), math.sin(HAND_MOUNT_YAW[side])
    t = np.eye(4)
    t[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    return t

# --- Psyonic Ability Hands ---------------------------------------------------------------------
HAND_JOINTS: tuple[str, ...] = (
    "index",
    "middle",
    "ring",
    "pinky",
    "thumb_flexor",
    "thumb_rotator",
)
HAND_DOF = len(HAND_JOINTS)
# Hardware command/measurement range in degrees (the paper's normalisation maxima). The thumb
# rotator is reported here as a positive angle; the hardware's sign (negative) is handled in the
# hand driver, the simulation's (negative joint axis) in the sim.
HAND_LOWER_DEG = np.zeros(HAND_DOF)
HAND_UPPER_DEG = np.array([110.0, 110.0, 110.0, 110.0, 90.0, 120.0])
# Commands below this are never sent (the authors' 5 degree floor keeps fingers off the stop).
HAND_COMMAND_FLOOR_DEG = 5.0
# Hardware hard limit of the position command (degrees), used by the protocol's scaling.
HAND_PROTOCOL_FULL_SCALE_DEG = 150.0
# Normalised reset: fingers open, thumb centred.
HAND_RESET_NORM = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.5])

# Four-bar linkage of each finger: PIP follows MCP (radians), measured by Psyonic.
PIP_COUPLING_SLOPE = 1.05851325
PIP_COUPLING_OFFSET = 0.72349796
# Simulation joint ranges (radians) from Psyonic's published model.
SIM_MCP_RANGE = (0.0, 1.74)
SIM_PIP_RANGE = (0.766, 2.61)
SIM_THUMB_FLEXOR_RANGE = (0.0, 1.91)
SIM_THUMB_ROTATOR_RANGE = (-2.09, 0.0)

FINGERS: tuple[str, ...] = ("index", "middle", "ring", "pinky", "thumb")
TOUCH_PER_FINGER = 6
TOUCH_PER_HAND = len(FINGERS) * TOUCH_PER_FINGER  # 30
TOUCH_MAX = 4095
TOUCH_IDLE_RANGE = (200, 400)
TOUCH_CONTACT_THRESHOLD = 1000

# --- Cameras -----------------------------------------------------------------------------------
CAMERAS: tuple[str, ...] = ("left_wrist", "right_wrist", "head")
CAMERA_HEIGHT, CAMERA_WIDTH = 480, 640
NETWORK_IMAGE_HEIGHT, NETWORK_IMAGE_WIDTH = 240, 320

# --- Vector layouts (dataset, policy) ----------------------------------------------------------
# 24-D action: left arm joints (rad), left hand (0..1), right arm joints (rad), right hand (0..1).
ACTION_LAYOUT: tuple[tuple[str, int], ...] = (
    ("left_arm", ARM_DOF),
    ("left_hand", HAND_DOF),
    ("right_arm", ARM_DOF),
    ("right_hand", HAND_DOF),
)
ACTION_DIM = sum(n for _, n in ACTION_LAYOUT)  # 24
# EEF pose per arm: translation (m) + axis-angle (rad).
EEF_POSE_DIM = 6
CONTROL_RATE_HZ = 10.0  # the paper's data and policy rate


def arm_joint_names(side: str) -> list[str]:
    """Fully qualified joint names of one arm, e.g. ``left_shoulder_pan_joint``."""
    check_side(side)
    return [f"{side}_{j}_joint" for j in ARM_JOINTS]


def hand_joint_names(side: str) -> list[str]:
    """Fully qualified actuated joint names of one hand, e.g. ``left_hand_index``."""
    check_side(side)
    return [f"{side}_hand_{j}" for j in HAND_JOINTS]


def check_side(side: str) -> str:
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}, got {side!r}")
    return side


def action_slices() -> dict[str, slice]:
    """Where each part of the 24-D action lives."""
    out, start = {}, 0
    for name, n in ACTION_LAYOUT:
        out[name] = slice(start, start + n)
        start += n
    return out


def arm_reset_rad(side: str) -> np.ndarray:
    return np.deg2rad(ARM_RESET_DEG[check_side(side)])


def hand_norm_to_deg(norm: np.ndarray) -> np.ndarray:
    """Normalised hand command (0..1 per joint) to degrees in the hardware range."""
    norm = np.clip(np.asarray(norm, dtype=float), 0.0, 1.0)
    return HAND_LOWER_DEG + norm * (HAND_UPPER_DEG - HAND_LOWER_DEG)


def hand_deg_to_norm(deg: np.ndarray) -> np.ndarray:
    """Hand joint angles in degrees to the normalised 0..1 range (the paper's fixed min/max)."""
    deg = np.asarray(deg, dtype=float)
    return (deg - HAND_LOWER_DEG) / (HAND_UPPER_DEG - HAND_LOWER_DEG)


def pip_from_mcp(mcp: np.ndarray | float) -> np.ndarray | float:
    """PIP angle (rad) that the four-bar linkage gives for an MCP angle (rad)."""
    return PIP_COUPLING_SLOPE * np.asarray(mcp) + PIP_COUPLING_OFFSET
