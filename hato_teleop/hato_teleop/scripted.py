"""A scripted operator: the controller stream a person would produce to do a sim task.

It reads privileged state (object poses, the arms' tool poses, hand joints) and moves two
virtual Quest controllers: pull the trigger to engage, move the hands along smooth paths, squeeze
the grip, push the thumbstick. It knows the teleop mapping the way a practised operator does (the
same Quest rotation, base yaw and translation scale as the arm controllers), so it decides where
to put its hand from where it wants the robot's hand to go, and it corrects for what it sees.
Seeded variation (timing, speed, path bends, rest poses, tremor, a mid-task re-clutch) makes
every demonstration different. Nothing here touches the sim directly: its output goes through
the same quest_reader -> arm/hand controller path as a human's.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hato import rig
from hato.robot import ability_hand
from hato_teleop.mapping import (
    DEFAULT_QUEST_ROTATION,
    DEFAULT_TRANSLATION_SCALE,
    ClutchMapper,
)
from hato_teleop.oculus import ControllerState, QuestFrame


def grasp_in_hand() -> np.ndarray:
    """Pose of the hand's grasp centre (between palm and finger roots) in the hand frame."""
    g = np.eye(4)
    g[:3, 3] = [0.0, 0.04, ability_hand.PALM_Z0 + 2 * ability_hand.PALM_HALF[2]]
    return g


def grasp_in_tool(side: str) -> np.ndarray:
    """Pose of the grasp centre in the flange frame; its axes are the hand's (z along the
    fingers, y the palm normal)."""
    return rig.hand_mount(side) @ grasp_in_hand()


def hand_frame(fingers: np.ndarray, palm_normal: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """A grasp frame from the finger direction (z) and the palm normal (y), orthonormalised."""
    z = np.asarray(fingers, dtype=float)
    z = z / np.linalg.norm(z)
    y = np.asarray(palm_normal, dtype=float)
    y = y - z * (y @ z)
    y = y / np.linalg.norm(y)
    t = np.eye(4)
    t[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    t[:3, 3] = pos
    return t


def _min_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def _slerp_rot(r0: np.ndarray, r1: np.ndarray, s: float) -> np.ndarray:
    """Rotation a fraction ``s`` of the way from r0 to r1 (about the fixed relative axis)."""
    dr = r1 @ r0.T
    c = min(1.0, max(-1.0, (np.trace(dr) - 1.0) / 2.0))
    th = math.acos(c)
    if th < 1e-9:
        return r1.copy()
    if math.pi - th < 1e-6:  # half turn: any perpendicular axis, take the eigenvector
        w, v = np.linalg.eigh(dr + dr.T)
        axis = v[:, np.argmax(w)]
    else:
        axis = np.array([dr[2, 1] - dr[1, 2], dr[0, 2] - dr[2, 0], dr[1, 0] - dr[0, 1]])
        axis /= 2.0 * math.sin(th)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    a = s * th
    return (np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * k @ k) @ r0


def jittered(thumb: tuple[float, float], jitter) -> tuple[float, float]:
    """A (flexor, rotator) thumb setting with the seed's jitter added to each."""
    return thumb[0] + float(jitter[0]), thumb[1] + float(jitter[1])


def position(t: np.ndarray) -> np.ndarray:
    return t[:3, 3]


def axis_x(t: np.ndarray) -> np.ndarray:
    return t[:3, 0]


@dataclass
class OperatorObservation:
    """What the operator sees (all from the sim's privileged state)."""

    t: float = 0.0
    objects: dict[str, np.ndarray] = field(default_factory=dict)  # 4x4 world
    eef: dict[str, np.ndarray] = field(default_factory=dict)  # 4x4 in the arm base frame
    arm_q: dict[str, np.ndarray] = field(default_factory=dict)
    hand_q: dict[str, np.ndarray] = field(default_factory=dict)  # hardware radians
    task: str = ""
    success: bool = False
    thumb: str = ability_hand.RIG_THUMB  # the hands' thumb model (the grasps are tuned per model)

    def ready(self) -> bool:
        return bool(self.objects) and all(s in self.eef and s in self.hand_q for s in rig.SIDES)

    def tool_world(self, side: str) -> np.ndarray:
        return rig.arm_base_pose(side) @ self.eef[side]

    def grasp_world(self, side: str) -> np.ndarray:
        return self.tool_world(side) @ grasp_in_tool(side)


# A target is computed when its phase starts, from what the operator sees then.
Target = Callable[[OperatorObservation], np.ndarray]


def moved(side: str, d) -> Target:
    """The target: that hand's grasp pose as seen when the phase starts, shifted by ``d`` (m)."""
    def f(o: OperatorObservation) -> np.ndarray:
        out = o.grasp_world(side).copy()
        out[:3, 3] += d
        return out
    return f


@dataclass
class ArmAction:
    target: Target | None = None  # grasp-centre pose (world) to move to; None = keep still
    grip: float | None = None  # grip press to reach over the phase (None = keep)
    thumb: tuple[float, float] | None = None  # (flexor, rotator) 0..1 to reach (None = keep)
    # Let go of the thumbstick from this phase on: the thumb keeps its reference whatever it
    # reads (until a later phase sets a new ``thumb`` goal).
    thumb_off: bool = False
    correct: bool = True  # close the loop on the seen hand position (free-space motion)
    straight: bool = False  # no path bend: a careful move beside an object that could tip


@dataclass
class Phase:
    name: str
    duration: float  # nominal seconds (scaled by the seed's pace)
    arms: dict[str, ArmAction] = field(default_factory=dict)
    settle: float = 0.0  # extra still time at the end


class _ArmState:
    """One virtual hand: its controller pose, trigger, grip, stick and the mapping replica."""

    def __init__(self, side: str, rng: np.random.Generator, scale: float,
                 quest_rotation: np.ndarray, thumb_mapping: str):
        self.side = side
        self.mapper = ClutchMapper(side, scale, quest_rotation)
        # Rest pose in the Quest stream's frame (x left, y down, z toward the operator).
        x = (0.18 if side == "left" else -0.18) + rng.uniform(-0.03, 0.03)
        self.ctrl = np.eye(4)
        self.ctrl[:3, 3] = [x, 0.35 + rng.uniform(-0.04, 0.04), -0.3 + rng.uniform(-0.04, 0.04)]
        self.rest = self.ctrl[:3, 3].copy()
        self.trigger = 0.0
        self.grip = 0.0
        self.stick = np.zeros(2)
        self.thumb_mapping = thumb_mapping
        self.thumb_goal = np.array([0.5, 0.5])
        # True: nudge the stick while watching the thumb (free space); False: hands off the
        # stick (a grasp does not wait on what the thumb reads).
        self.thumb_tracking = True
        self.grip_from = self.grip_to = 0.0
        self.start: np.ndarray | None = None  # grasp pose (world) at the phase start
        self.goal: np.ndarray | None = None
        self.bend = np.zeros(3)
        self.bias = np.zeros(3)  # the operator's learned correction (world, m)
        self.drift = np.zeros(3)
        self.correct = True


class ScriptedOperator:
    """Plays a task's phases on two virtual controllers. ``step`` once per Quest frame."""

    def __init__(self, task: str, seed: int = 0, translation_scale: float =
                 DEFAULT_TRANSLATION_SCALE, quest_rotation: np.ndarray | None = None,
                 thumb_mapping: str = "relative", thumb: str = ability_hand.RIG_THUMB):
        if thumb not in ability_hand.THUMB_MODELS:
            raise ValueError(f"thumb must be one of {ability_hand.THUMB_MODELS}, got {thumb!r}")
        if task not in _plans():
            raise ValueError(f"no scripted operator for task {task!r}; have {sorted(_plans())}")
        if thumb_mapping not in ("relative", "absolute"):
            raise ValueError(f"thumb_mapping must be relative or absolute, got {thumb_mapping!r}")
        self.scale = float(translation_scale)
        self.qrot = DEFAULT_QUEST_ROTATION if quest_rotation is None else quest_rotation
        self.thumb_mapping = thumb_mapping
        self.thumb = thumb
        self.reset(task, seed)

    def reset(self, task: str, seed: int) -> None:
        if task not in _plans():
            raise ValueError(f"no scripted operator for task {task!r}; have {sorted(_plans())}")
        from hato_teleop.plans import check_thumb

        check_thumb(task, self.thumb)
        self.task, self.seed = task, int(seed)
        self.rng = np.random.default_rng([int(seed), 4242])
        self.pace = float(self.rng.uniform(0.85, 1.2))
        self.arms = {s: _ArmState(s, self.rng, self.scale, self.qrot, self.thumb_mapping)
                     for s in rig.SIDES}
        self.plan: list[Phase] | None = None
        self.i = -1
        self.t_phase = 0.0
        self.dur = 0.0
        self.t_engage = float(self.rng.uniform(0.15, 0.5))
        self.t0: float | None = None
        self.done = False
        # One mid-task re-clutch on some seeds (release, bring the hand back, re-engage).
        self.reclutch_phase = int(self.rng.integers(1, 4)) if self.rng.random() < 0.5 else -1
        self.reclutch = None

    @property
    def phase(self) -> str:
        if self.plan is None or self.i < 0:
            return "start"
        return "done" if self.done else self.plan[self.i].name

    # --- the loop ------------------------------------------------------------------------
    def step(self, obs: OperatorObservation) -> QuestFrame:
        if self.t0 is None:
            self.t0 = obs.t
            obs.thumb = self.thumb
            self.plan = _plans()[self.task](obs, self.rng)
        t = obs.t - self.t0
        if t >= self.t_engage:
            self._run_plan(obs, t)
        return self._frame(obs)

    def _engage(self, a: _ArmState, obs: OperatorObservation) -> None:
        a.trigger = float(self.rng.uniform(0.85, 1.0))
        a.mapper.update(a.ctrl, a.trigger, obs.eef[a.side])

    def _run_plan(self, obs: OperatorObservation, t: float) -> None:
        assert self.plan is not None
        engaged_now = False
        for a in self.arms.values():
            if a.trigger <= 0.5 and self.reclutch is None:
                self._engage(a, obs)
                engaged_now = True
        if engaged_now:  # the frame that engages keeps the hand still (it is the reference)
            return
        if self.reclutch is not None:
            if self._do_reclutch(obs, t):
                return
        if self.i < 0 or t - self.t_phase >= self.dur:
            if self.i + 1 >= len(self.plan):
                self.done = True
                self._hold(obs)
                return
            if self.i + 1 == self.reclutch_phase and self.reclutch is None:
                self.reclutch_phase = -1
                self.reclutch = (t, {s: a.ctrl.copy() for s, a in self.arms.items()})
                for a in self.arms.values():
                    a.trigger = 0.0  # release: the arms hold while the hands come back
                    a.mapper.update(a.ctrl, 0.0, obs.eef[a.side])
                return
            self.i += 1
            self._start_phase(self.plan[self.i], obs, t)
        ph = self.plan[self.i]
        move = ph.duration * self.pace
        s = (t - self.t_phase) / move if move > 0 else 1.0
        for side, a in self.arms.items():
            self._drive(a, ph.arms.get(side), obs, s)

    def _do_reclutch(self, obs: OperatorObservation, t: float) -> bool:
        t0, start = self.reclutch
        dt = t - t0
        if dt < 0.4:
            k = _min_jerk(dt / 0.4)
            for s, a in self.arms.items():  # bring the hand 40% of the way back to its rest
                a.ctrl[:3, 3] = start[s][:3, 3] + 0.4 * k * (a.rest - start[s][:3, 3])
                self._thumb(a, obs)  # the thumb keeps doing what it was doing
            return True
        for a in self.arms.values():
            self._engage(a, obs)
        self.reclutch = None
        self.t_engage = -math.inf
        return True

    def _start_phase(self, ph: Phase, obs: OperatorObservation, t: float) -> None:
        self.t_phase = t
        jitter = float(self.rng.uniform(0.9, 1.15))
        self.dur = ph.duration * self.pace * jitter + ph.settle
        for side, a in self.arms.items():
            act = ph.arms.get(side)
            a.start = a.goal if a.goal is not None else obs.grasp_world(side)
            if act is not None and act.target is not None:
                a.goal = act.target(obs)
                a.correct = act.correct
                d = a.goal[:3, 3] - a.start[:3, 3]
                n = float(np.linalg.norm(d))
                # A path bend sideways of the motion, a few per cent of its length.
                perp = np.cross(d, self.rng.normal(size=3)) if n > 0.02 else np.zeros(3)
                pn = float(np.linalg.norm(perp))
                bend = float(self.rng.uniform(0.0, 0.12))  # drawn either way: same stream
                a.bend = perp / pn * n * bend if pn > 0 and not act.straight else np.zeros(3)
            else:
                a.goal = a.start
                a.bend = np.zeros(3)
            a.grip_from = a.grip
            a.grip_to = a.grip if act is None or act.grip is None else act.grip
            if act is not None and act.thumb is not None:
                a.thumb_goal = np.array(act.thumb, dtype=float)
                a.thumb_tracking = True
            if act is not None and act.thumb_off:
                a.thumb_tracking = False

    def _drive(self, a: _ArmState, act: ArmAction | None, obs: OperatorObservation,
               s: float) -> None:
        k = _min_jerk(s)
        want = np.eye(4)
        want[:3, :3] = _slerp_rot(a.start[:3, :3], a.goal[:3, :3], k)
        want[:3, 3] = (a.start[:3, 3] + k * (a.goal[:3, 3] - a.start[:3, 3])
                       + math.sin(math.pi * k) * a.bend)
        seen = obs.grasp_world(a.side)
        if a.correct and s >= 1.0:
            # Holding still: nudge the hand until the robot hand is where it should be.
            a.bias += 0.02 * (want[:3, 3] - seen[:3, 3])
            a.bias = np.clip(a.bias, -0.03, 0.03)
        want[:3, 3] += a.bias
        tool_world = want @ np.linalg.inv(grasp_in_tool(a.side))
        tool_base = np.linalg.inv(rig.arm_base_pose(a.side)) @ tool_world
        if a.trigger > 0.5:
            c = a.mapper.controller_for_target(tool_base)
            # Hand drift: slow, smooth wander of a few tenths of a millimetre (a human hand
            # is not still, but it does not vibrate at the frame rate either).
            a.drift = 0.97 * a.drift + self.rng.normal(0.0, 0.00004, 3)
            c[:3, 3] += a.drift
            a.ctrl = c
        # Grip: press proportionally over the first part of the phase.
        g = min(1.0, s / 0.6) if s >= 0 else 0.0
        a.grip = a.grip_from + g * (a.grip_to - a.grip_from)
        self._thumb(a, obs)

    def _thumb(self, a: _ArmState, obs: OperatorObservation) -> None:
        if a.thumb_mapping == "absolute":
            goal = a.thumb_goal  # (flexor, rotator) -> stick (x: rotator, y: flexor)
            a.stick = np.clip(np.array([2 * goal[1] - 1, 2 * goal[0] - 1]), -1, 1)
            return
        if not a.thumb_tracking:
            a.stick = np.zeros(2)
            return
        deg = np.rad2deg(obs.hand_q[a.side])
        upper = rig.HAND_UPPER_DEG[4:]
        seen = (deg[4:] - rig.HAND_COMMAND_FLOOR_DEG) / (upper - rig.HAND_COMMAND_FLOOR_DEG)
        err = a.thumb_goal - seen
        # A person keeps nudging the stick while watching the thumb: the relative mapping
        # integrates, so the thumb settles where it should (and stays there under load).
        push = np.where(np.abs(err) > 0.04, np.clip(4.0 * err, -1.0, 1.0), 0.0)
        # Goals at the ends of the range: push all the way.
        push = np.where((a.thumb_goal >= 0.999) & (err > 0), 1.0, push)
        push = np.where((a.thumb_goal <= 0.001) & (err < 0), -1.0, push)
        a.stick = np.array([push[1], push[0]])

    def _hold(self, obs: OperatorObservation) -> None:
        for a in self.arms.values():
            self._thumb(a, obs)

    def frame(self) -> QuestFrame:
        """The controllers as they are now, without a step (nothing seen yet)."""
        return self._frame(None)

    def _frame(self, obs: OperatorObservation | None) -> QuestFrame:
        f = QuestFrame()
        for side, a in self.arms.items():
            f.controllers[side] = ControllerState(
                pose=a.ctrl.copy(), trigger=a.trigger, grip=a.grip,
                thumbstick=(float(a.stick[0]), float(a.stick[1])),
                trigger_pressed=a.trigger > 0.5, grip_pressed=a.grip > 0.5)
        return f


def _plans() -> dict:
    from hato_teleop.plans import PLANS

    return PLANS


def make_operator(task: str, seed: int = 0, **kwargs) -> ScriptedOperator:
    return ScriptedOperator(task, seed, **kwargs)
