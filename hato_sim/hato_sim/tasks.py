"""The four paper tasks: scene objects, seeded initial states, and pickup/success detectors.

A detector reads a :class:`Snapshot` (object poses and velocities, which bodies touch which, hand
positions), so it can be checked on constructed states without running physics. A
:class:`TaskMonitor` adds what needs time: pickup latches once seen, success counts only after the
pickup and must hold continuously for ``STABLE_S`` seconds ("stably" in the paper's task
definitions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hato_sim.layout import TABLE_TOP_Z, WORKSPACE_CENTER

STABLE_S = 0.5  # how long a success condition must hold
REST_SPEED = 0.05  # m/s: an object moving slower than this is "at rest"
LIFT_M = 0.03  # an object this far above its resting height is "picked up"

HANDS = ("left_hand", "right_hand")
SUPPORTS = ("table", "floor")


@dataclass
class Snapshot:
    """What the detectors see: poses, velocities and contacts of the task objects."""

    pos: dict[str, np.ndarray]
    quat: dict[str, np.ndarray]  # (w, x, y, z)
    linvel: dict[str, np.ndarray]
    contacts: set[frozenset[str]] = field(default_factory=set)  # pairs of entity names
    hand_pos: dict[str, np.ndarray] = field(default_factory=dict)  # palm centres, world

    def touching(self, a: str, b: str) -> bool:
        return frozenset((a, b)) in self.contacts

    def touching_any(self, a: str, others) -> bool:
        return any(self.touching(a, b) for b in others)

    def speed(self, name: str) -> float:
        return float(np.linalg.norm(self.linvel[name]))

    def up_axis(self, name: str) -> np.ndarray:
        w, x, y, z = self.quat[name]
        return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def _fmt(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.ravel(v))


# Object geoms collide with everything (world and robot); see hato.robot.ur5e for the bits.
_OBJ = 'contype="1" conaffinity="3"'


def _free_body(name: str, geoms: str) -> str:
    return f'<body name="{name}" pos="0 0 -5"><freejoint name="{name}_free"/>{geoms}</body>'


def _ring(prefix: str, n: int, radius: float, thick: float, z0: float, z1: float, rgba: str,
          extra: str = "") -> str:
    """A cylindrical wall of ``n`` thin boxes (a hollow vessel without mesh collisions)."""
    out = []
    half_w = radius * math.tan(math.pi / n) + thick / 2
    for k in range(n):
        a = 2 * math.pi * k / n
        c, s = math.cos(a), math.sin(a)
        q = yaw_quat(a)
        out.append(
            f'<geom name="{prefix}{k}" type="box" pos="{(radius + thick / 2) * c:.5g} '
            f'{(radius + thick / 2) * s:.5g} {(z0 + z1) / 2:.5g}" quat="{_fmt(q)}" '
            f'size="{thick / 2:.5g} {half_w:.5g} {(z1 - z0) / 2:.5g}" rgba="{rgba}" {_OBJ} '
            f"{extra}/>"
        )
    return "".join(out)


def _cone(prefix: str, n: int, r0: float, r1: float, thick: float, z0: float, z1: float,
          rgba: str, extra: str = "") -> str:
    """A conical wall of ``n`` thin boxes from radius ``r0`` at ``z0`` to ``r1`` at ``z1``."""
    out = []
    slope = math.atan2(r0 - r1, z1 - z0)  # the wall's lean towards the axis
    half_len = math.hypot(r0 - r1, z1 - z0) / 2 + thick / 2
    half_w = r0 * math.tan(math.pi / n) + thick / 2
    rm = (r0 + r1) / 2 + thick / 2 * math.cos(slope)
    zm = (z0 + z1) / 2 + thick / 2 * math.sin(slope)
    cl, sl = math.cos(-slope / 2), math.sin(-slope / 2)  # the lean: about the box's y
    for k in range(n):
        a = 2 * math.pi * k / n
        ca, sa = math.cos(a / 2), math.sin(a / 2)
        q = (ca * cl, -sa * sl, ca * sl, sa * cl)  # yaw(a) * lean
        out.append(
            f'<geom name="{prefix}{k}" type="box" pos="{rm * math.cos(a):.5g} '
            f'{rm * math.sin(a):.5g} {zm:.5g}" quat="{_fmt(q)}" '
            f'size="{thick / 2:.5g} {half_w:.5g} {half_len:.5g}" rgba="{rgba}" {_OBJ} '
            f"{extra}/>"
        )
    return "".join(out)


class Task:
    """A task: its MJCF, a seeded randomiser and the pickup/success detectors."""

    name = ""
    objects: tuple[str, ...] = ()  # free bodies whose poses are published
    inits: tuple[str, ...] = ("default",)
    # A trial succeeds only after its pickup was seen (the TaskMonitor latches it): an end state
    # that was never worked for (objects placed there, a pile never lifted) is not a success.
    requires_pickup = True

    def mjcf(self) -> str:
        """Fixtures and free bodies added to the world body."""
        raise NotImplementedError

    def initial_state(self, rng: np.random.Generator, init: str) -> dict[str, np.ndarray]:
        """Free-joint qpos (7: xyz + wxyz) of every free body, drawn from ``rng``."""
        raise NotImplementedError

    def pickup_now(self, s: Snapshot) -> bool:
        raise NotImplementedError

    def success_now(self, s: Snapshot) -> bool:
        raise NotImplementedError

    def free_bodies(self) -> tuple[str, ...]:
        return self.objects

    def entity_of_body(self, body: str) -> str | None:
        """Which detector entity a body belongs to (None: not of interest)."""
        return body if body in self.free_bodies() or body in self.fixtures() else None

    def fixtures(self) -> tuple[str, ...]:
        return ()

    def check_init(self, init: str) -> str:
        if init not in self.inits:
            raise ValueError(f"task {self.name!r} has initialisations {self.inits}, got {init!r}")
        return init


def _pose(xyz, yaw: float = 0.0) -> np.ndarray:
    return np.concatenate([np.asarray(xyz, dtype=float), yaw_quat(yaw)])


class SlipperyHandover(Task):
    """A smooth, low-friction object on a box; one hand picks it up, hands it to the other."""

    name = "slippery_handover"
    objects = ("object",)
    giver, receiver = "right_hand", "left_hand"
    BOX_HALF = (0.10, 0.06, 0.05)
    BOX_XY = (WORKSPACE_CENTER[0] - 0.16, WORKSPACE_CENTER[1])
    RADIUS, HALF_LEN = 0.022, 0.08  # a capsule about the size of a banana
    HANDS_APART_M = 0.10
    # Smooth surface: a low friction that wins over the finger pads' (geom priority), where
    # MuJoCo would otherwise take the larger of the two.
    FRICTION = 0.5

    @property
    def box_top(self) -> float:
        return TABLE_TOP_Z + 2 * self.BOX_HALF[2]

    def fixtures(self):
        return ("box",)

    def mjcf(self) -> str:
        bx, by = self.BOX_XY
        hx, hy, hz = self.BOX_HALF
        box = (f'<body name="box" pos="{bx} {by} {TABLE_TOP_Z + hz}"><geom name="box_geom" '
               f'type="box" size="{hx} {hy} {hz}" rgba="0.55 0.42 0.30 1" {_OBJ}/></body>')
        obj = _free_body("object", (
            f'<geom name="object_geom" type="capsule" size="{self.RADIUS} {self.HALF_LEN}" '
            f'quat="0.7071068 0 0.7071068 0" mass="0.12" rgba="0.95 0.85 0.15 1" '
            f'friction="{self.FRICTION} 0.005 0.0001" priority="1" {_OBJ}/>'))
        return box + obj

    def initial_state(self, rng, init):
        self.check_init(init)
        bx, by = self.BOX_XY
        x = bx + rng.uniform(-0.02, 0.02)
        y = by + rng.uniform(-0.02, 0.02)
        yaw = rng.uniform(-0.3, 0.3)  # long axis roughly across the table, between the hands
        return {"object": _pose([x, y, self.box_top + self.RADIUS + 1e-4], yaw)}

    def _off_support(self, s: Snapshot) -> bool:
        lifted = s.pos["object"][2] > self.box_top + self.RADIUS + LIFT_M
        return lifted and not s.touching_any("object", ("box", *SUPPORTS))

    def pickup_now(self, s):
        """The giver alone lifts the object off the box (the receiver taking it straight off the
        box is no handover)."""
        return (self._off_support(s) and s.touching("object", self.giver)
                and not s.touching("object", self.receiver))

    def success_now(self, s):
        """After the giver's pickup: the receiver alone holds it still, the hands apart."""
        apart = np.linalg.norm(s.hand_pos["left_hand"] - s.hand_pos["right_hand"])
        return (self._off_support(s) and s.touching("object", self.receiver)
                and not s.touching("object", self.giver) and s.speed("object") < REST_SPEED
                and apart > self.HANDS_APART_M)


class BlockStacking(Task):
    """Move a red+blue two-block pile onto a yellow block with two hands."""

    name = "block_stacking"
    objects = ("red_block", "blue_block", "yellow_block")
    inits = ("default", "rare")
    HALF = 0.035  # 7 cm cubes: a pile two hands can squeeze
    PILE_XY = (WORKSPACE_CENTER[0] - 0.09, WORKSPACE_CENTER[1])
    TARGET_XY = (WORKSPACE_CENTER[0] + 0.11, WORKSPACE_CENTER[1])
    moved = ("red_block", "blue_block")

    def mjcf(self) -> str:
        h = self.HALF
        out = []
        for name, rgba in (("red_block", "0.85 0.15 0.12 1"), ("blue_block", "0.15 0.3 0.85 1"),
                           ("yellow_block", "0.95 0.82 0.1 1")):
            out.append(_free_body(name, (
                f'<geom name="{name}_geom" type="box" size="{h} {h} {h}" mass="0.08" '
                f'rgba="{rgba}" friction="0.9 0.01 0.0005" {_OBJ}/>')))
        return "".join(out)

    def initial_state(self, rng, init):
        self.check_init(init)
        h = self.HALF
        px = self.PILE_XY[0] + rng.uniform(-0.03, 0.03)
        py = self.PILE_XY[1] + rng.uniform(-0.02, 0.02)
        tx = self.TARGET_XY[0] + rng.uniform(-0.03, 0.03)
        ty = self.TARGET_XY[1] + rng.uniform(-0.02, 0.02)
        if init == "rare":  # blocks turned every which way (about the vertical)
            yaws = rng.uniform(-math.pi, math.pi, 3)
            # the top block may also sit shifted on the bottom one
            dx, dy = rng.uniform(-0.012, 0.012, 2)
        else:
            yaws = rng.uniform(-0.12, 0.12, 3)
            dx = dy = 0.0
        z0 = TABLE_TOP_Z + h + 1e-4
        return {
            "red_block": _pose([px, py, z0], yaws[0]),
            "blue_block": _pose([px + dx, py + dy, z0 + 2 * h + 1e-4], yaws[1]),
            "yellow_block": _pose([tx, ty, z0], yaws[2]),
        }

    def pickup_now(self, s):
        """Both moved blocks in the air (off the table and the yellow block), held by hands."""
        rest = TABLE_TOP_Z + self.HALF
        off = all(s.pos[b][2] > rest + LIFT_M
                  and not s.touching_any(b, (*SUPPORTS, "yellow_block")) for b in self.moved)
        return off and any(s.touching_any(b, HANDS) for b in self.moved)

    def success_now(self, s):
        """Released and at rest on the yellow block in the order the pile started in: red on
        yellow, blue on red."""
        h = self.HALF
        y = s.pos["yellow_block"]
        for level, b in enumerate(self.moved, start=1):  # bottom to top, as initialised
            p = s.pos[b]
            if abs(p[2] - (y[2] + 2 * h * level)) > 0.015:
                return False
            if np.linalg.norm(p[:2] - y[:2]) > 1.2 * h:
                return False
            if s.touching_any(b, HANDS) or s.speed(b) > REST_SPEED:
                return False
        return not s.touching_any("yellow_block", HANDS)


class WinePouring(Task):
    """Grasp a bottle of beads and a cup on a stool, pour, put both back."""

    name = "wine_pouring"
    N_BEADS = 24
    BEAD_R = 0.0065
    STOOL_HALF = (0.16, 0.11, 0.04)
    BOTTLE_R, BOTTLE_H, NECK_R, NECK_H = 0.034, 0.17, 0.016, 0.06
    # A sloped shoulder, as a wine bottle has, up to BOTTLE_H: beads lying on the low side slide
    # into the neck once the neck points more than its slope (about 24 degrees) below level. A
    # flat one holds them back until the bottle is nearly upside down.
    SHOULDER_H = 0.04
    CUP_R, CUP_H = 0.036, 0.075
    BEADS_IN_CUP = 0.5  # fraction of beads that must end in the cup

    objects = ("bottle", "cup")

    @property
    def stool_top(self) -> float:
        return TABLE_TOP_Z + 2 * self.STOOL_HALF[2]

    def bead_names(self) -> list[str]:
        return [f"bead{i:02d}" for i in range(self.N_BEADS)]

    def free_bodies(self):
        return (*self.objects, *self.bead_names())

    def fixtures(self):
        return ("stool",)

    def mjcf(self) -> str:
        sx, sy, sz = self.STOOL_HALF
        cx, cy = WORKSPACE_CENTER
        stool = (f'<body name="stool" pos="{cx} {cy} {TABLE_TOP_Z + sz}"><geom name="stool_geom" '
                 f'type="box" size="{sx} {sy} {sz}" rgba="0.45 0.33 0.22 1" {_OBJ}/></body>')
        glass = "0.55 0.75 0.6 0.55"
        R, H, nr, nh, t = self.BOTTLE_R, self.BOTTLE_H, self.NECK_R, self.NECK_H, 0.004
        hs = self.SHOULDER_H
        bottle_body = (_ring("bottle_wall", 12, R, t, 0.0, H - hs, glass,
                             'mass="0.02" friction="1.0 0.01 0.001"')
                       + _cone("bottle_shoulder", 12, R, nr, t, H - hs, H, glass, 'mass="0.0013"'))
        bottle = _free_body("bottle", (
            f'<geom name="bottle_bottom" type="cylinder" size="{R + t} {t / 2}" pos="0 0 {t / 2}" '
            f'mass="0.25" rgba="{glass}" {_OBJ}/>'
            + bottle_body
            + _ring("bottle_neck", 8, nr, t, H, H + nh, glass, 'mass="0.005"')))
        cup = _free_body("cup", (
            f'<geom name="cup_bottom" type="cylinder" size="{self.CUP_R + t} {t / 2}" '
            f'pos="0 0 {t / 2}" mass="0.06" rgba="0.9 0.9 0.95 0.8" {_OBJ}/>'
            + _ring("cup_wall", 10, self.CUP_R, t, 0.0, self.CUP_H, "0.9 0.9 0.95 0.8",
                    'mass="0.008"')))
        beads = "".join(
            _free_body(b, f'<geom name="{b}_geom" type="sphere" size="{self.BEAD_R}" '
                          f'mass="0.002" rgba="0.7 0.85 1 1" {_OBJ}/>')
            for b in self.bead_names())
        return stool + bottle + cup + beads

    def initial_state(self, rng, init):
        self.check_init(init)
        cx, cy = WORKSPACE_CENTER
        z = self.stool_top + 1e-4
        bottle = _pose([cx - 0.08 + rng.uniform(-0.015, 0.015), cy + rng.uniform(-0.02, 0.02),
                        z], rng.uniform(-math.pi, math.pi))
        cup = _pose([cx + 0.08 + rng.uniform(-0.015, 0.015), cy + rng.uniform(-0.02, 0.02), z],
                    rng.uniform(-math.pi, math.pi))
        out = {"bottle": bottle, "cup": cup}
        # Beads stacked in layers inside the bottle.
        per_layer = 6
        r_ring = self.BOTTLE_R - self.BEAD_R - 0.004
        for i, b in enumerate(self.bead_names()):
            layer, k = divmod(i, per_layer)
            a = 2 * math.pi * (k + 0.5 * (layer % 2)) / per_layer
            rr = r_ring * (0.9 if k % 2 else 0.55)
            out[b] = _pose([bottle[0] + rr * math.cos(a), bottle[1] + rr * math.sin(a),
                            z + 0.006 + self.BEAD_R + layer * 2.1 * self.BEAD_R])
        return out

    def beads_in_cup(self, s: Snapshot) -> int:
        c = s.pos["cup"]
        n = 0
        for b in self.bead_names():
            d = s.pos[b] - c
            if np.hypot(d[0], d[1]) < self.CUP_R and -0.005 < d[2] < self.CUP_H:
                n += 1
        return n

    def pickup_now(self, s):
        return all(s.pos[o][2] > self.stool_top + LIFT_M and s.touching_any(o, HANDS)
                   for o in self.objects)

    def success_now(self, s):
        """Beads in the cup; bottle and cup back, upright and let go, on the stool or table."""
        if self.beads_in_cup(s) < self.BEADS_IN_CUP * self.N_BEADS:
            return False
        for o in self.objects:
            upright = s.up_axis(o)[2] > 0.95
            standing = s.touching_any(o, ("stool", "table"))
            if not (upright and standing) or s.touching_any(o, HANDS) or s.speed(o) > REST_SPEED:
                return False
        return True


class SteakServing(Task):
    """Hold the pan, take the spatula, lift the steak out of the pan and serve it on the plate."""

    name = "steak_serving"
    objects = ("pan", "steak", "spatula", "plate")
    tools = ("pan", "spatula")
    PAN_R, PLATE_R = 0.09, 0.10
    STEAK_HALF = (0.045, 0.032, 0.008)
    # A frying pan's handle rises from the rim (about 14 degrees here): a handle lying flat a
    # centimetre above the table leaves no room for fingers to close under it.
    PAN_HANDLE_Z = (0.025, 0.06)
    STEAK_EDGE_R = 0.008  # the rounded edge's radius (the steak's half thickness)
    BLADE_HALF = (0.045, 0.04, 0.001)
    NECK_RISE = 0.05  # the handle's start above the blade's bottom
    # A turner about 30 cm long: a hand holding the handle stays clear of the pan's rim while
    # the blade reaches across the pan.
    HANDLE_LEN = 0.18

    def mjcf(self) -> str:
        t = 0.004
        steel = "0.25 0.25 0.27 1"
        pan = _free_body("pan", (
            f'<geom name="pan_bottom" type="cylinder" size="{self.PAN_R + t} {t / 2}" '
            f'pos="0 0 {t / 2}" mass="0.35" rgba="{steel}" {_OBJ}/>'
            + _ring("pan_rim", 14, self.PAN_R, t, 0.0, 0.03, steel, 'mass="0.01"')
            + f'<geom name="pan_handle" type="capsule" fromto="{self.PAN_R + 0.01} 0 '
              f'{self.PAN_HANDLE_Z[0]} {self.PAN_R + 0.15} 0 {self.PAN_HANDLE_Z[1]}" size="0.012" '
              f'mass="0.1" rgba="0.1 0.1 0.1 1" friction="1.2 0.01 0.001" {_OBJ}/>'))
        steak = _free_body("steak", self._steak_geoms())
        spatula = _free_body("spatula", self._spatula_geoms())
        plate = _free_body("plate", (
            f'<geom name="plate_geom" type="cylinder" size="{self.PLATE_R} 0.005" pos="0 0 0.005" '
            f'mass="0.4" rgba="0.95 0.95 0.95 1" friction="0.8 0.01 0.001" {_OBJ}/>'))
        return pan + steak + spatula + plate

    def _steak_geoms(self) -> str:
        """A steak with rounded edges: a box core inside four capsules along its sides.

        A cooked steak's edges are round, not cut square; a square bottom edge would meet a
        spatula's leading edge face-on at the pan floor, and no edge could get under it.
        """
        sx, sy, sz = self.STEAK_HALF
        r = self.STEAK_EDGE_R
        cx, cy = sx - r, sy - r
        meat = f'rgba="0.45 0.2 0.12 1" friction="0.6 0.01 0.001" {_OBJ}'
        out = [f'<geom name="steak_geom" type="box" size="{cx:.5g} {cy:.5g} {sz}" mass="0.11" '
               f'{meat}/>']
        edges = [(f"-{cx:.5g} {y:.5g} 0 {cx:.5g} {y:.5g} 0") for y in (-cy, cy)]
        edges += [(f"{x:.5g} -{cy:.5g} 0 {x:.5g} {cy:.5g} 0") for x in (-cx, cx)]
        for k, ft in enumerate(edges):
            out.append(f'<geom name="steak_edge{k}" type="capsule" fromto="{ft}" size="{r}" '
                       f'mass="0.01" {meat}/>')
        return "".join(out)

    def _spatula_geoms(self) -> str:
        """A turner: a thin blade, an offset neck, a handle.

        The neck rises steeply so the handle clears the pan's rim while the blade lies nearly
        flat on the pan's floor (a real turner's offset); a straight spatula would have to stay
        steep inside a rimmed pan, and a steep blade pushes the steak instead of sliding under.
        The blade is 2 mm steel (80 g) and the handle hollow plastic (25 g): the turner lies on
        its blade with the handle clear of the table, where fingers can close around it.
        """
        steel = f'rgba="0.7 0.7 0.72 1" {_OBJ}'
        t = self.BLADE_HALF[2]
        bx, by = self.BLADE_HALF[:2]
        nz = self.NECK_RISE
        return (
            f'<geom name="spatula_blade" type="box" size="{bx} {by} {t}" pos="0 0 {t}" '
            f'mass="0.08" friction="0.5 0.01 0.001" {steel}/>'
            f'<geom name="spatula_neck" type="capsule" fromto="{bx} 0 {2 * t + 0.002} '
            f'{bx + 0.025} 0 {nz}" size="0.006" mass="0.015" {steel}/>'
            f'<geom name="spatula_handle" type="capsule" fromto="{bx + 0.025} 0 {nz} '
            f'{bx + 0.025 + self.HANDLE_LEN} 0 {nz + 0.01}" size="0.013" mass="0.025" '
            f'rgba="0.15 0.1 0.08 1" '
            f'friction="1.2 0.01 0.001" {_OBJ}/>')

    def initial_state(self, rng, init):
        self.check_init(init)
        cx, cy = WORKSPACE_CENTER
        z = TABLE_TOP_Z + 1e-4
        pan_xy = np.array([cx + 0.17, cy]) + rng.uniform(-0.02, 0.02, 2)
        # Pan handle points towards the left arm (+x), spatula handle towards the right (-x).
        return {
            "pan": _pose([*pan_xy, z], rng.uniform(-0.2, 0.2)),
            "steak": _pose([*(pan_xy + rng.uniform(-0.02, 0.02, 2)),
                            z + 0.004 + self.STEAK_HALF[2] + 1e-3], rng.uniform(-math.pi, math.pi)),
            "spatula": _pose([cx - 0.12 + rng.uniform(-0.02, 0.02), cy + 0.02, z],
                             math.pi + rng.uniform(-0.2, 0.2)),
            "plate": _pose([cx - 0.05 + rng.uniform(-0.02, 0.02), cy - 0.22, z], 0.0),
        }

    def pickup_now(self, s):
        return all(s.pos[o][2] > TABLE_TOP_Z + LIFT_M and s.touching_any(o, HANDS)
                   for o in ("pan", "spatula"))

    def success_now(self, s):
        """The steak at rest on the plate alone; pan and spatula each held or put down."""
        d = s.pos["steak"] - s.pos["plate"]
        served = (s.touching("steak", "plate") and np.hypot(d[0], d[1]) < self.PLATE_R
                  and not s.touching_any("steak", ("spatula", "pan", *HANDS, *SUPPORTS))
                  and s.speed("steak") < REST_SPEED)
        return served and all(self._held_or_put_down(s, o) for o in self.tools)

    def _held_or_put_down(self, s: Snapshot, o: str) -> bool:
        if s.touching(o, "floor"):
            return False  # dropped
        if s.touching_any(o, HANDS):
            return True
        resting_on = ("table", "plate", *(t for t in self.tools if t != o))
        return s.touching_any(o, resting_on) and s.speed(o) < REST_SPEED


TASKS: dict[str, type[Task]] = {t.name: t for t in (SlipperyHandover, BlockStacking, WinePouring,
                                                   SteakServing)}


def make_task(name: str) -> Task:
    try:
        return TASKS[name]()
    except KeyError:
        raise ValueError(f"unknown task {name!r}; known tasks: {sorted(TASKS)}") from None


class TaskMonitor:
    """Latches pickup and requires the success condition to hold for ``STABLE_S``."""

    def __init__(self, task: Task, stable_s: float = STABLE_S):
        self.task = task
        self.stable_s = stable_s
        self.reset()

    def reset(self) -> None:
        self.pickup = False
        self.success = False
        self._since: float | None = None

    def update(self, s: Snapshot, t: float) -> None:
        if self.task.pickup_now(s):
            self.pickup = True
        if self.task.success_now(s) and (self.pickup or not self.task.requires_pickup):
            if self._since is None:
                self._since = t
            self.success = t - self._since >= self.stable_s
        else:
            self._since = None
            self.success = False
