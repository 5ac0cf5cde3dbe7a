"""The simulated rig, without middleware: physics, servos, touch, cameras and task detectors.

Units follow hato.rig: arm joints in radians, hand joints in hardware-convention radians
(deg2rad of the hardware degrees, thumb rotator positive), touch as 12-bit raw readings, poses of
the arm flange in the arm base frame. The sim bridge node is a thin wrapper around :class:`Sim`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from hato import rig
from hato.robot import ability_hand
from hato_sim import scene
from hato_sim.render import RgbdRenderer
from hato_sim.tasks import Snapshot, Task, TaskMonitor, make_task

# Touch model: idle baseline (per sensor, drawn at reset) + gain * normal force + noise.
TOUCH_GAIN_PER_N = 450.0
TOUCH_NOISE_STD = 6.0
# Detectors run at this rate (they need contacts, which are cheap to read but not free).
DETECT_HZ = 50.0
# Depth beyond this reads 0 (no return), as on a RealSense.
DEPTH_MAX_M = 10.0
# The arm setpoint follows each new command over the interval since the previous command (a
# servoJ-like lookahead), never faster than the rated joint speed.
MAX_COMMAND_INTERVAL_S = 0.1
# A joint found further than this outside its range after a physics step counts as a limit event
# (it is put back either way; MuJoCo's soft limits let joints through by micro-radians routinely).
LIMIT_COUNT_RAD = 1e-4


class SimulationDiverged(RuntimeError):
    """MuJoCo found a non-finite or huge acceleration or velocity; the episode is lost."""


# MuJoCo's default warning handler appends to MUJOCO_LOG.TXT in the working directory and prints;
# a divergence then resets mjData (time 0, every body at its model pose) and carries on, so a
# simulation that blew up would silently continue from a teleported state. The last warning is
# kept here instead, and Sim.step turns the reset into an error naming what diverged.
_last_warning = {"text": ""}


def _on_mujoco_warning(text: str) -> None:
    _last_warning["text"] = text.strip()


mujoco.set_mju_user_warning(_on_mujoco_warning)


class Sim:
    """One simulated rig with one task loaded.

    ``reset`` picks the task/seed/initialisation; ``set_*_targets`` set servo targets; ``step``
    advances physics; the getters read state in the hardware drivers' units.
    """

    def __init__(self, task: str = "block_stacking", seed: int = 0, init: str = "default",
                 camera_height: int = rig.CAMERA_HEIGHT, camera_width: int = rig.CAMERA_WIDTH,
                 physics_hz: float = 1.0 / scene.TIMESTEP, thumb: str = ability_hand.RIG_THUMB):
        if thumb not in ability_hand.THUMB_MODELS:
            raise ValueError(f"thumb must be one of {ability_hand.THUMB_MODELS}, got {thumb!r}")
        self.thumb = thumb  # the hands' thumb model (ability_hand.THUMB_MODELS)
        if not 200.0 <= float(physics_hz) <= 2000.0:
            raise ValueError(f"physics_hz must be within 200..2000 (the servo gains are tuned "
                             f"for 500), got {physics_hz}")
        if int(camera_height) <= 0 or int(camera_width) <= 0:
            raise ValueError(f"camera size must be positive, got {camera_height}x{camera_width}")
        self._timestep = 1.0 / float(physics_hz)
        self.camera_height = int(camera_height)
        self.camera_width = int(camera_width)
        self.model: mujoco.MjModel | None = None
        self.data: mujoco.MjData | None = None
        self.task: Task | None = None
        self._renderers: dict[tuple[int, int], RgbdRenderer] = {}
        self.episode = 0
        self.reset(task, seed, init)

    # --- setup -----------------------------------------------------------------------------
    def _load(self, task: Task) -> None:
        self.close_renderers()
        m = scene.build_model(task, self.camera_height, self.camera_width, self.thumb)
        m.opt.timestep = self._timestep
        self.model, self.data, self.task = m, mujoco.MjData(m), task
        name = lambda kind, n: mujoco.mj_name2id(m, kind, n)  # noqa: E731
        J, A, B = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_ACTUATOR, mujoco.mjtObj.mjOBJ_BODY
        self._arm_qadr, self._arm_vadr, self._arm_pos_act, self._arm_vel_act = {}, {}, {}, {}
        self._hand_qadr, self._hand_act, self._pip_qadr, self._touch_adr = {}, {}, {}, {}
        self._hand_vadr = {}
        self._base_T, self._tool_body, self._palm_site = {}, {}, {}
        for s in rig.SIDES:
            jids = [name(J, j) for j in rig.arm_joint_names(s)]
            self._arm_qadr[s] = np.array([m.jnt_qposadr[j] for j in jids])
            self._arm_vadr[s] = np.array([m.jnt_dofadr[j] for j in jids])
            self._arm_pos_act[s] = np.array([name(A, f"{j}_pos") for j in rig.arm_joint_names(s)])
            self._arm_vel_act[s] = np.array([name(A, f"{j}_vel") for j in rig.arm_joint_names(s)])
            hj = [name(J, j) for j in rig.hand_joint_names(s)]
            self._hand_qadr[s] = np.array([m.jnt_qposadr[j] for j in hj])
            self._hand_vadr[s] = np.array([m.jnt_dofadr[j] for j in hj])
            self._hand_act[s] = np.array([name(A, f"{j}_pos") for j in rig.hand_joint_names(s)])
            self._pip_qadr[s] = np.array(
                [m.jnt_qposadr[name(J, f"{s}_hand_{f}_pip")] for f in rig.FINGERS[:4]])
            sens = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, n)
                    for n in ability_hand.touch_sensor_names(s)]
            self._touch_adr[s] = np.array([m.sensor_adr[i] for i in sens])
            self._base_T[s] = scene.base_pose(s)
            self._tool_body[s] = name(B, f"{s}_tool0")
            self._palm_site[s] = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{s}_palm_center")
            for ids, what in ((jids, "arm joints"), (hj, "hand joints"), (sens, "touch sensors")):
                if min(ids) < 0:
                    raise RuntimeError(f"scene is missing {s} {what}")
        self._dt = float(m.opt.timestep)
        self._inv_dt = 1.0 / self._dt
        self._detect_every = max(1, round(1.0 / (DETECT_HZ * self._dt)))  # physics steps
        self._vmax_dt = np.tile(rig.ARM_MAX_VELOCITY * self._dt, (2, 1))
        pos = np.concatenate([self._arm_pos_act[s] for s in rig.SIDES])
        vel = np.concatenate([self._arm_vel_act[s] for s in rig.SIDES])
        n = 2 * rig.ARM_DOF
        if not (np.array_equal(pos, np.arange(pos[0], pos[0] + n))
                and np.array_equal(vel, np.arange(vel[0], vel[0] + n))):
            raise RuntimeError("scene must list the arm servos contiguously (left then right)")
        self._pos_slice = slice(int(pos[0]), int(pos[0]) + n)
        self._vel_slice = slice(int(vel[0]), int(vel[0]) + n)
        self._setup_limits()
        self._camera_id = {c: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, c)
                           for c in rig.CAMERAS}
        if min(self._camera_id.values()) < 0:
            raise RuntimeError(f"scene is missing a camera of {rig.CAMERAS}")
        # Contact bookkeeping: which detector entity each geom belongs to.
        self._geom_entity: list[str | None] = []
        hand_root = {s: name(B, f"{s}_hand") for s in rig.SIDES}
        for g in range(m.ngeom):
            b = int(m.geom_bodyid[g])
            ent: str | None = None
            if b == 0:
                ent = "floor" if mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) == "floor" \
                    else "table"
            else:
                bname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
                if bname == "table":
                    ent = "table"
                else:
                    for s in rig.SIDES:
                        if self._is_descendant(b, hand_root[s]):
                            ent = f"{s}_hand"
                    if ent is None:
                        ent = task.entity_of_body(bname)
            self._geom_entity.append(ent)
        self._free_qadr = {}
        for b in task.free_bodies():
            bid = name(B, b)
            if bid < 0:
                raise RuntimeError(f"task {task.name} has no body {b!r}")
            self._free_qadr[b] = (int(m.jnt_qposadr[m.body_jntadr[bid]]),
                                  int(m.jnt_dofadr[m.body_jntadr[bid]]), bid)

    def _setup_limits(self) -> None:
        """Index arrays for :meth:`_enforce_limits`: every arm and hand joint (PIPs included)."""
        m = self.model
        arm_q = np.concatenate([self._arm_qadr[s] for s in rig.SIDES])
        arm_v = np.concatenate([self._arm_vadr[s] for s in rig.SIDES])
        hand_j = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for s in rig.SIDES
                  for n in (*rig.hand_joint_names(s), *(f"{s}_hand_{f}_pip"
                                                        for f in rig.FINGERS[:4]))]
        hand_q = np.array([m.jnt_qposadr[j] for j in hand_j])
        hand_v = np.array([m.jnt_dofadr[j] for j in hand_j])
        self._arm_lim_q, self._arm_lim_v = arm_q, arm_v
        self._arm_vmax = np.tile(rig.ARM_MAX_VELOCITY, 2)
        self._lim_q = np.concatenate([arm_q, hand_q])
        self._lim_v = np.concatenate([arm_v, hand_v])
        self._lim_lo = np.concatenate([np.tile(rig.ARM_LOWER, 2), m.jnt_range[hand_j, 0]])
        self._lim_hi = np.concatenate([np.tile(rig.ARM_UPPER, 2), m.jnt_range[hand_j, 1]])
        self.limit_events = {"arm_speed": 0, "joint_range": 0}  # physics steps that were cut

    def _enforce_limits(self, arm_q_before: np.ndarray) -> None:
        """What the real rig guarantees whatever it is sent: no arm joint faster than its rated
        speed (over the step and at its end), and no arm or hand joint outside its range (joint
        limits in MuJoCo are soft and let a slammed finger through by degrees)."""
        d = self.data
        qa, va, vmax = self._arm_lim_q, self._arm_lim_v, self._arm_vmax
        q, v = d.qpos[qa], d.qvel[va]
        reach = vmax * self._dt
        q_ok = np.clip(q, arm_q_before - reach, arm_q_before + reach)
        v_ok = np.clip(v, -vmax, vmax)
        if np.any(q_ok != q) or np.any(v_ok != v):
            self.limit_events["arm_speed"] += 1
            d.qpos[qa], d.qvel[va] = q_ok, v_ok
        q, lo, hi = d.qpos[self._lim_q], self._lim_lo, self._lim_hi
        below, above = q < lo, q > hi
        if below.any() or above.any():
            if np.any(q < lo - LIMIT_COUNT_RAD) or np.any(q > hi + LIMIT_COUNT_RAD):
                self.limit_events["joint_range"] += 1
            v = d.qvel[self._lim_v]
            d.qpos[self._lim_q] = np.clip(q, lo, hi)
            d.qvel[self._lim_v] = np.where((below & (v < 0)) | (above & (v > 0)), 0.0, v)

    def _is_descendant(self, body: int, root: int) -> bool:
        m = self.model
        while body > 0:
            if body == root:
                return True
            body = int(m.body_parentid[body])
        return False

    def reset(self, task: str | None = None, seed: int | None = None,
              init: str | None = None) -> None:
        """Start a new episode: load ``task`` if it changed, draw the initial state from ``seed``."""
        task = task or (self.task.name if self.task else "block_stacking")
        t = make_task(task)
        init = init or "default"
        t.check_init(init)
        if seed is None:
            seed = getattr(self, "seed", -1) + 1
        seed = int(seed)
        if seed < 0:
            raise ValueError(f"seed must be >= 0, got {seed}")
        if self.task is None or self.task.name != t.name:
            self._load(t)
        m, d = self.model, self.data
        self.seed, self.init = seed, init
        rng = np.random.default_rng(seed)
        t_keep = float(d.time)  # simulated time runs on across episodes (/clock never goes back)
        mujoco.mj_resetData(m, d)
        d.time = t_keep
        for s in rig.SIDES:
            q = rig.arm_reset_rad(s)
            d.qpos[self._arm_qadr[s]] = q
            hw = np.deg2rad(rig.hand_norm_to_deg(rig.HAND_RESET_NORM))
            sim_h = ability_hand.hardware_rad_to_sim(hw)
            d.qpos[self._hand_qadr[s]] = sim_h
            d.qpos[self._pip_qadr[s]] = rig.pip_from_mcp(sim_h[:4])
            d.ctrl[self._hand_act[s]] = sim_h
        for b, qpos in self.task.initial_state(rng, init).items():
            a = self._free_qadr[b][0]
            d.qpos[a:a + 7] = qpos
        # Arm servo state, row 0 left, row 1 right (arrays: the tick runs every 2 ms).
        self._sv_setpoint = np.stack([d.qpos[self._arm_qadr[s]] for s in rig.SIDES])
        self._sv_start = self._sv_setpoint.copy()
        self._sv_goal = self._sv_setpoint.copy()
        self._sv_t0 = np.full((2, 1), -1.0)  # interpolation start (s) per arm ...
        self._sv_inv_dur = np.ones((2, 1))  # ... and 1 / its duration (done when t >= t0 + dur)
        self._sv_last_cmd: list[float | None] = [None, None]
        self._sv_active = False
        d.ctrl[self._pos_slice] = self._sv_setpoint.ravel()
        d.ctrl[self._vel_slice] = 0.0
        self._touch_idle = {s: rng.uniform(rig.TOUCH_IDLE_RANGE[0] + 30,
                                           rig.TOUCH_IDLE_RANGE[1] - 30, rig.TOUCH_PER_HAND)
                            for s in rig.SIDES}
        self._touch_rng = np.random.default_rng([seed, 7])
        self.monitor = TaskMonitor(self.task)
        # The servo and the detectors run on the episode's own clock, counted in physics steps:
        # with the absolute time their float rounding would depend on how long the sim ran
        # before, and contacts grow such a difference into another outcome.
        self._ticks = 0
        self.episode += 1
        mujoco.mj_forward(m, d)
        self._kin_stale = False
        # Let the objects settle onto their supports before the episode starts.
        self.step(int(0.2 / m.opt.timestep))
        self._t0_ticks = self._ticks
        self.monitor.reset()

    # --- commands ----------------------------------------------------------------------------
    def set_arm_targets(self, side: str, q: np.ndarray) -> None:
        """Joint targets (rad) of one arm, as a servoJ stream: clipped to the joint limits."""
        rig.check_side(side)
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (rig.ARM_DOF,) or not np.all(np.isfinite(q)):
            raise ValueError(f"{side} arm target must be {rig.ARM_DOF} finite values, got {q}")
        q = np.clip(q, rig.ARM_LOWER, rig.ARM_UPPER)
        i = rig.SIDES.index(side)
        now = self._episode_now()
        last = self._sv_last_cmd[i]
        interval = (now - last) if last is not None else 0.0
        self._sv_start[i] = self._sv_setpoint[i]
        self._sv_goal[i] = q
        dur = min(max(interval, 0.0), MAX_COMMAND_INTERVAL_S)
        if dur > 0.0:
            self._sv_t0[i], self._sv_inv_dur[i] = now, 1.0 / dur
        else:  # the first command of a stream: go straight for it (rate-limited)
            self._sv_t0[i], self._sv_inv_dur[i] = now - 1.0, 1.0
        self._sv_last_cmd[i] = now
        self._sv_active = True

    def hold_arm(self, side: str) -> None:
        """Stop the arm where it is (what the bridge does when commands go stale)."""
        i = rig.SIDES.index(rig.check_side(side))
        q = self.arm_q(side)
        self._sv_start[i] = self._sv_goal[i] = self._sv_setpoint[i] = q
        self._sv_t0[i], self._sv_inv_dur[i] = self._episode_now() - 1.0, 1.0
        self._sv_last_cmd[i] = None
        self._sv_active = True

    def set_hand_targets(self, side: str, q: np.ndarray, normalized: bool = False) -> None:
        """Hand targets in hato.rig order: hardware-convention radians, or 0..1 if ``normalized``.

        Commands below the hardware's 5 degree floor are raised to it, as the real driver does.
        """
        rig.check_side(side)
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (rig.HAND_DOF,) or not np.all(np.isfinite(q)):
            raise ValueError(f"{side} hand target must be {rig.HAND_DOF} finite values, got {q}")
        deg = rig.hand_norm_to_deg(q) if normalized else np.rad2deg(q)
        deg = np.clip(deg, rig.HAND_COMMAND_FLOOR_DEG, rig.HAND_UPPER_DEG)
        self.data.ctrl[self._hand_act[side]] = ability_hand.hardware_rad_to_sim(np.deg2rad(deg))

    # --- physics -----------------------------------------------------------------------------
    def _servo_tick(self) -> None:
        if not self._sv_active:
            return
        d = self.data
        t = (self._ticks + 1) * self._dt  # the time this step ends at
        a = np.minimum((t - self._sv_t0) * self._sv_inv_dur, 1.0)
        want = self._sv_start + a * (self._sv_goal - self._sv_start)
        vmax = self._vmax_dt
        step = np.minimum(np.maximum(want - self._sv_setpoint, -vmax), vmax)
        self._sv_setpoint += step
        d.ctrl[self._pos_slice] = self._sv_setpoint.ravel()
        d.ctrl[self._vel_slice] = (step * self._inv_dt).ravel()
        if not step.any() and a.min() >= 1.0:
            self._sv_active = False  # settled: nothing changes until the next command

    def step(self, n: int = 1) -> None:
        """Advance physics by ``n`` steps of 2 ms, running the detectors at DETECT_HZ."""
        m, d = self.model, self.data
        for _ in range(int(n)):
            self._servo_tick()
            t_before = d.time
            arm_q = d.qpos[self._arm_lim_q]
            mujoco.mj_step(m, d)
            if d.time < t_before:  # MuJoCo reset the data after a divergence
                raise SimulationDiverged(self._divergence(t_before))
            self._enforce_limits(arm_q)
            self._ticks += 1
            if self._ticks % self._detect_every == 0:
                self.monitor.update(self.snapshot(), self._episode_now())
        self._kin_stale = True
        if not np.all(np.isfinite(d.qpos)):
            raise RuntimeError("simulation diverged (non-finite state); reset it")

    def _episode_now(self) -> float:
        """Simulated seconds since the reset, from the physics-step count (exact to repeat)."""
        return self._ticks * self._dt

    def _divergence(self, t: float) -> str:
        m = self.model
        text = _last_warning["text"] or "MuJoCo reset the simulation"
        where = ""
        if " DOF " in text:
            try:
                j = int(m.dof_jntid[int(text.split(" DOF ")[1].split(".")[0])])
                joint = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
                body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.jnt_bodyid[j]))
                where = f" (joint {joint} of body {body})"
            except (ValueError, IndexError):
                pass
        return (f"simulation diverged at t={t:.3f} s{where}: {text}; reset the episode "
                f"(task {self.task.name}, seed {self.seed})")

    def _sync(self) -> None:
        """Bring body poses up to the current joint positions (mj_step leaves them one step old)."""
        if self._kin_stale:
            mujoco.mj_kinematics(self.model, self.data)
            self._kin_stale = False

    @property
    def time(self) -> float:
        """Simulated seconds since the episode started."""
        return (self._ticks - getattr(self, "_t0_ticks", 0)) * self._dt

    @property
    def sim_time(self) -> float:
        return float(self.data.time)

    @property
    def timestep(self) -> float:
        return float(self.model.opt.timestep)

    # --- state -------------------------------------------------------------------------------
    def arm_q(self, side: str) -> np.ndarray:
        return self.data.qpos[self._arm_qadr[rig.check_side(side)]].copy()

    def arm_qd(self, side: str) -> np.ndarray:
        return self.data.qvel[self._arm_vadr[rig.check_side(side)]].copy()

    def tool_pose_world(self, side: str) -> np.ndarray:
        b = self._tool_body[rig.check_side(side)]
        self._sync()
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[b].reshape(3, 3)
        T[:3, 3] = self.data.xpos[b]
        return T

    def eef_pose(self, side: str) -> np.ndarray:
        """4x4 pose of the flange (tool0) in the arm base frame (what the UR controller reports)."""
        return np.linalg.inv(self._base_T[side]) @ self.tool_pose_world(side)

    def base_pose(self, side: str) -> np.ndarray:
        return self._base_T[rig.check_side(side)].copy()

    def hand_q(self, side: str) -> np.ndarray:
        """Hand joints in hardware-convention radians, hato.rig order."""
        return ability_hand.sim_to_hardware_rad(self.data.qpos[self._hand_qadr[rig.check_side(side)]])

    def hand_qd(self, side: str) -> np.ndarray:
        """Hand joint velocities in hardware-convention rad/s, hato.rig order."""
        return ability_hand.sim_to_hardware_rate(
            self.data.qvel[self._hand_vadr[rig.check_side(side)]])

    def hand_sim_q(self, side: str) -> np.ndarray:
        return self.data.qpos[self._hand_qadr[rig.check_side(side)]].copy()

    def pip_q(self, side: str) -> np.ndarray:
        return self.data.qpos[self._pip_qadr[rig.check_side(side)]].copy()

    def touch_force(self, side: str) -> np.ndarray:
        """Raw normal force (N) on each of the 30 touch sites."""
        return self.data.sensordata[self._touch_adr[rig.check_side(side)]].copy()

    def touch(self, side: str) -> np.ndarray:
        """30 raw 12-bit readings (finger-major: index, middle, ring, pinky, thumb)."""
        f = self.touch_force(side)
        noise = self._touch_rng.normal(0.0, TOUCH_NOISE_STD, f.shape)
        v = self._touch_idle[side] + TOUCH_GAIN_PER_N * f + noise
        return np.clip(np.rint(v), 0, rig.TOUCH_MAX).astype(np.uint16)

    def palm_position(self, side: str) -> np.ndarray:
        self._sync()
        return self.data.site_xpos[self._palm_site[rig.check_side(side)]].copy()

    def object_poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World pose (xyz, quaternion wxyz) of each task object (privileged information)."""
        out = {}
        for b in self.task.objects:
            a = self._free_qadr[b][0]
            out[b] = (self.data.qpos[a:a + 3].copy(), self.data.qpos[a + 3:a + 7].copy())
        return out

    def set_object_pose(self, name: str, pos: np.ndarray, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
        """Place a free body (for constructed test states and scripted setups)."""
        a, v, _ = self._free_qadr[name]
        self.data.qpos[a:a + 3] = pos
        self.data.qpos[a + 3:a + 7] = quat
        self.data.qvel[v:v + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)
        self._kin_stale = False

    def contacts(self) -> set[frozenset[str]]:
        """Pairs of detector entities (objects, hands, table, fixtures) in contact now."""
        out: set[frozenset[str]] = set()
        d = self.data
        ent = self._geom_entity
        for i in range(d.ncon):
            c = d.contact[i]
            a, b = ent[c.geom1], ent[c.geom2]
            if a is not None and b is not None and a != b:
                out.add(frozenset((a, b)))
        return out

    def snapshot(self) -> Snapshot:
        d = self.data
        pos, quat, vel = {}, {}, {}
        for b, (a, v, _) in self._free_qadr.items():
            pos[b] = d.qpos[a:a + 3].copy()
            quat[b] = d.qpos[a + 3:a + 7].copy()
            vel[b] = d.qvel[v:v + 3].copy()
        hand_pos = {f"{s}_hand": self.palm_position(s) for s in rig.SIDES}
        return Snapshot(pos, quat, vel, self.contacts(), hand_pos)

    @property
    def pickup(self) -> bool:
        return self.monitor.pickup

    @property
    def success(self) -> bool:
        return self.monitor.success

    # --- cameras -----------------------------------------------------------------------------
    def _renderer(self, h: int, w: int) -> RgbdRenderer:
        key = (h, w)
        r = self._renderers.get(key)
        if r is None:
            g = self.model.vis.global_
            g.offheight, g.offwidth = max(h, g.offheight), max(w, g.offwidth)
            r = RgbdRenderer(self.model, h, w)
            self._renderers[key] = r
        return r

    def render(self, camera: str, height: int | None = None, width: int | None = None,
               depth: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
        """RGB (HxWx3 uint8) and depth (HxW uint16 millimetres, 0 = no return) of one camera."""
        if camera not in rig.CAMERAS:
            raise ValueError(f"unknown camera {camera!r}; cameras are {rig.CAMERAS}")
        h = int(height or self.camera_height)
        w = int(width or self.camera_width)
        if h <= 0 or w <= 0:
            raise ValueError(f"camera size must be positive, got {h}x{w}")
        self._sync()
        rgb, dist = self._renderer(h, w).render(self.data, self._camera_id[camera], depth)
        if dist is None:
            return rgb, None
        # like a RealSense z16 stream: millimetres, 0 where nothing is in range
        valid = (dist > 0.0) & (dist < DEPTH_MAX_M)
        return rgb, np.where(valid, np.rint(dist * 1000.0), 0.0).astype(np.uint16)

    def camera_intrinsics(self, camera: str, height: int | None = None,
                          width: int | None = None) -> np.ndarray:
        """3x3 pinhole matrix K of a camera at the given resolution."""
        h = int(height or self.camera_height)
        w = int(width or self.camera_width)
        cid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cid < 0:
            raise ValueError(f"unknown camera {camera!r}")
        fovy = math.radians(float(self.model.cam_fovy[cid]))
        f = 0.5 * h / math.tan(fovy / 2)
        return np.array([[f, 0.0, w / 2.0], [0.0, f, h / 2.0], [0.0, 0.0, 1.0]])

    def close_renderers(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers = {}

    def close(self) -> None:
        self.close_renderers()
