"""MJCF of the whole simulated rig: table, two UR5e arms with Ability Hands, cameras, task objects.

Arms and hands come from hato.robot (the same text pinocchio parses for IK); mounting comes from
hato.rig. Collision bits: robot geoms (contype 2, conaffinity 1) touch the world and objects;
world and object geoms use 1/3. On top of that each hand touches the other hand and the other arm
(set_robot_collisions); arm-to-arm and a hand with its own arm stay off, which keeps contact
detection cheap.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from hato import rig
from hato.robot import ability_hand, ur5e
from hato_sim import layout
from hato_sim.tasks import Task

TIMESTEP = 0.002  # 500 Hz, the UR5e servo rate

# Arm servo: position gain (Nm/rad) and velocity gain (Nm s/rad) per joint; the velocity term
# tracks the command stream's own velocity (a servoJ-like feed-forward).
ARM_KP = np.array([3000.0, 3000.0, 2000.0, 500.0, 500.0, 400.0])
ARM_KV = np.array([110.0, 110.0, 70.0, 14.0, 14.0, 10.0])

def _fmt(v) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(v))


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)])


def camera_xyaxes(look: np.ndarray, up: np.ndarray) -> str:
    """MJCF ``xyaxes`` of a camera looking along ``look`` with ``up`` towards the image top."""
    z = -np.asarray(look, dtype=float)
    z /= np.linalg.norm(z)
    y = np.asarray(up, dtype=float) - z * (np.asarray(up) @ z)
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    return _fmt(np.concatenate([x, y]))


def wrist_camera(side: str) -> str:
    """A camera on the back of the palm looking past the fingers, tilted towards the palm side."""
    tilt = math.radians(25.0)
    look = np.array([0.0, math.sin(tilt), math.cos(tilt)])
    up = np.array([0.0, -1.0, 0.0])
    return (f'<camera name="{side}_wrist" pos="0 -0.08 0.02" xyaxes="{camera_xyaxes(look, up)}" '
            f'fovy="{layout.WRIST_CAMERA_FOVY}"/>')


def base_pose(side: str) -> np.ndarray:
    """4x4 pose of an arm base in the world frame (hato.rig.arm_base_pose)."""
    return rig.arm_base_pose(side)


def hand_mount_quat(side: str) -> str:
    """MJCF quaternion of the hand on the flange, from hato.rig.hand_mount."""
    yaw = rig.HAND_MOUNT_YAW[side]
    return _fmt(yaw_quat(yaw))


def _arm(side: str, thumb: str) -> str:
    hand = ability_hand.hand_mjcf_body(side, quat=hand_mount_quat(side), extra=wrist_camera(side),
                                       thumb=thumb)
    body = ur5e.arm_mjcf_body(side, tool_children=hand, gravcomp=True)
    pos = rig.ARM_BASE_XYZ[side]
    return (f'<body name="{side}_mount" pos="{_fmt(pos)}" '
            f'quat="{_fmt(yaw_quat(rig.ARM_BASE_YAW[side]))}">\n{body}\n</body>')


def _arm_position_actuators(side: str) -> str:
    out = []
    for i, j in enumerate(rig.arm_joint_names(side)):
        lim = ur5e.JOINT_TORQUE_LIMIT[i]
        out.append(f'<position name="{j}_pos" joint="{j}" kp="{ARM_KP[i]:.6g}" '
                   f'forcerange="{-lim} {lim}" ctrlrange="{rig.ARM_LOWER[i]:.8g} '
                   f'{rig.ARM_UPPER[i]:.8g}"/>')
    return "\n".join(out)


def _arm_velocity_actuators(side: str) -> str:
    out = []
    for i, j in enumerate(rig.arm_joint_names(side)):
        out.append(f'<velocity name="{j}_vel" joint="{j}" kv="{ARM_KV[i]:.6g}" '
                   f'ctrlrange="{-rig.ARM_MAX_VELOCITY[i]:.6g} {rig.ARM_MAX_VELOCITY[i]:.6g}"/>')
    return "\n".join(out)


def _hand_actuators(side: str) -> str:
    out = []
    ranges = ability_hand.sim_joint_ranges()
    for j, name in zip(rig.HAND_JOINTS, rig.hand_joint_names(side), strict=True):
        lo, hi = ranges[j]
        thumb = j.startswith("thumb")
        kp = ability_hand.THUMB_KP if thumb else ability_hand.FINGER_KP
        tau = ability_hand.THUMB_TORQUE if thumb else ability_hand.FINGER_TORQUE
        out.append(f'<position name="{name}_pos" joint="{name}" kp="{kp}" '
                   f'forcerange="{-tau} {tau}" ctrlrange="{lo:.6g} {hi:.6g}"/>')
    return "\n".join(out)


def _sensors(side: str) -> str:
    return "\n".join(f'<touch name="{n}" site="{n}"/>'
                     for n in ability_hand.touch_sensor_names(side))


def build_mjcf(task: Task, camera_height: int = rig.CAMERA_HEIGHT,
               camera_width: int = rig.CAMERA_WIDTH, thumb: str = ability_hand.RIG_THUMB) -> str:
    """The complete MJCF document of the rig with one task's objects; ``thumb`` is the hands'
    thumb model (ability_hand.THUMB_MODELS)."""
    tx, ty = layout.TABLE_CENTER_XY
    hx, hy, hz = layout.TABLE_HALF
    rx, ry = layout.RISER_CENTER_XY
    rhx, rhy, rhz = layout.RISER_HALF
    top = layout.TABLE_TOP_Z
    look = layout.HEAD_CAMERA_TARGET - layout.HEAD_CAMERA_POS
    head_axes = camera_xyaxes(look, np.array([0.0, 0.0, 1.0]))
    off_w, off_h = max(camera_width, 640), max(camera_height, 480)
    legs = "".join(
        f'<geom name="table_leg{k}" type="box" pos="{tx + sx * (hx - 0.05):.4g} '
        f'{ty + sy * (hy - 0.05):.4g} {(top - 2 * hz) / 2:.4g}" size="0.03 0.03 '
        f'{(top - 2 * hz) / 2:.4g}" rgba="0.35 0.27 0.2 1" contype="0" conaffinity="0"/>'
        for k, (sx, sy) in enumerate([(1, 1), (1, -1), (-1, 1), (-1, -1)]))
    return f"""<mujoco model="hato_{task.name}">
<compiler angle="radian" autolimits="true"/>
<option timestep="{TIMESTEP}" integrator="implicitfast" solver="Newton" iterations="20"
        ls_iterations="8" cone="pyramidal" noslip_iterations="0">
  <flag warmstart="enable"/>
</option>
<size memory="64M"/>
<visual>
  <global offwidth="{off_w}" offheight="{off_h}"/>
  <!-- no multisampling, coarse tessellation of round shapes: software rendering stays fast -->
  <quality shadowsize="0" offsamples="0" numslices="16" numstacks="8"/>
  <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.05 0.05 0.05"/>
  <map znear="0.01" zfar="20"/>
</visual>
<default>
  <geom solref="0.004 1" solimp="0.95 0.99 0.001" friction="1 0.01 0.001"/>
</default>
<asset>
  <texture name="floor_tex" type="2d" builtin="checker" rgb1="0.62 0.62 0.6" rgb2="0.55 0.55 0.53"
           width="256" height="256"/>
  <material name="floor_mat" texture="floor_tex" texrepeat="6 6"/>
  <texture name="table_tex" type="2d" builtin="flat" rgb1="0.78 0.72 0.62" width="16"
           height="16"/>
  <material name="table_mat" texture="table_tex"/>
</asset>
<worldbody>
  <light name="key" pos="0.6 0.4 2.6" dir="-0.25 -0.4 -1" directional="true" castshadow="false"
         diffuse="0.55 0.55 0.55"/>
  <geom name="floor" type="plane" size="4 4 0.1" material="floor_mat" contype="1"
        conaffinity="3"/>
  <body name="table" pos="{tx} {ty} {top - hz}">
    <geom name="table_top" type="box" size="{hx} {hy} {hz}" material="table_mat" contype="1"
          conaffinity="3"/>
  </body>
  {legs}
  <geom name="riser" type="box" pos="{rx} {ry} {top + rhz}" size="{rhx} {rhy} {rhz}"
        rgba="0.3 0.3 0.32 1" contype="1" conaffinity="3"/>
  <camera name="head" pos="{_fmt(layout.HEAD_CAMERA_POS)}" xyaxes="{head_axes}"
          fovy="{layout.HEAD_CAMERA_FOVY}"/>
  {_arm("left", thumb)}
  {_arm("right", thumb)}
  {task.mjcf()}
</worldbody>
<equality>
{ability_hand.hand_equalities("left")}
{ability_hand.hand_equalities("right")}
</equality>
<actuator>
{_arm_position_actuators("left")}
{_arm_position_actuators("right")}
{_arm_velocity_actuators("left")}
{_arm_velocity_actuators("right")}
{_hand_actuators("left")}
{_hand_actuators("right")}
</actuator>
<sensor>
{_sensors("left")}
{_sensors("right")}
</sensor>
</mujoco>
"""


def build_model(task: Task, camera_height: int = rig.CAMERA_HEIGHT,
                camera_width: int = rig.CAMERA_WIDTH,
                thumb: str = ability_hand.RIG_THUMB) -> mujoco.MjModel:
    m = mujoco.MjModel.from_xml_string(build_mjcf(task, camera_height, camera_width, thumb))
    set_robot_collisions(m, True)
    return m


# Collision bits between robot parts, on top of hato.robot's (robot geoms: contype 2,
# conaffinity 1, so they touch the world and objects only). Each hand and each arm gets a bit of
# its own; a hand's conaffinity takes the other hand's and the other arm's bits. A hand never
# collides with itself or its own arm (they meet at the mount), nor the arms with each other.
_PART_BIT = {"left_hand": 4, "right_hand": 8, "left_arm": 16, "right_arm": 32}
_HITS = {"left_hand": ("right_hand", "right_arm"), "right_hand": ("left_hand", "left_arm"),
         "left_arm": (), "right_arm": ()}


def robot_part(m: mujoco.MjModel, body: int) -> str | None:
    """Which robot part (``{side}_hand`` or ``{side}_arm``) a body belongs to, if any."""
    names = []
    while body > 0:
        names.append(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, body) or "")
        body = int(m.body_parentid[body])
    for side in rig.SIDES:
        if f"{side}_hand" in names:
            return f"{side}_hand"
        if f"{side}_mount" in names:
            return f"{side}_arm"
    return None


def set_robot_collisions(m: mujoco.MjModel, enabled: bool) -> None:
    """Let the hands touch each other and the other arm (``enabled``), or no robot part touch
    another (hato.robot's bits alone)."""
    for g in range(m.ngeom):
        part = robot_part(m, int(m.geom_bodyid[g]))
        if part is None or not int(m.geom_contype[g]) & ur5e.ROBOT_CONTYPE:
            continue  # not a colliding robot geom (visual-only geoms stay so)
        m.geom_contype[g] = ur5e.ROBOT_CONTYPE | (_PART_BIT[part] if enabled else 0)
        m.geom_conaffinity[g] = ur5e.ROBOT_CONAFFINITY | (
            sum(_PART_BIT[o] for o in _HITS[part]) if enabled else 0)
