"""Task detectors on constructed states, seeded resets, and each task's scene standing still."""

from __future__ import annotations

import numpy as np
import pytest
from hato_sim.layout import TABLE_TOP_Z
from hato_sim.sim import Sim
from hato_sim.tasks import (
    STABLE_S,
    TASKS,
    BlockStacking,
    SlipperyHandover,
    Snapshot,
    SteakServing,
    TaskMonitor,
    WinePouring,
)

from hato import rig

UP = np.array([1.0, 0.0, 0.0, 0.0])
STILL = np.zeros(3)


def snap(pos, contacts=(), vel=None, quat=None, hands=((0.2, -0.4, 1.0), (-0.2, -0.4, 1.0))):
    return Snapshot(
        pos={k: np.asarray(v, float) for k, v in pos.items()},
        quat={k: (quat or {}).get(k, UP) for k in pos},
        linvel={k: np.asarray((vel or {}).get(k, STILL), float) for k in pos},
        contacts={frozenset(c) for c in contacts},
        hand_pos={"left_hand": np.asarray(hands[0], float),
                  "right_hand": np.asarray(hands[1], float)},
    )


# --- slippery handover ------------------------------------------------------------------------

def _handover_states(t):
    high = t.box_top + 0.2
    return ({"object": (-0.16, -0.45, t.box_top + t.RADIUS)}, {"object": (0.0, -0.45, high)})


def test_handover_detectors():
    t = SlipperyHandover()
    on_box, held = _handover_states(t)
    # resting on the box: nothing
    s = snap(on_box, [("object", "box")])
    assert not t.pickup_now(s) and not t.success_now(s)
    # the giver holds it up: pickup, not success
    s = snap(held, [("object", "right_hand")])
    assert t.pickup_now(s) and not t.success_now(s)
    # both hands on it (mid-handover): not yet, and no pickup by one hand either
    both = snap(held, [("object", "right_hand"), ("object", "left_hand")])
    assert not t.success_now(both) and not t.pickup_now(both)
    # the receiver alone holds it, hands apart: success (the monitor also wants the pickup)
    s = snap(held, [("object", "left_hand")])
    assert t.success_now(s)
    assert not t.pickup_now(s)  # the receiver holding it is not the giver's pickup
    # ... but not with the hands closer than 10 cm
    close = ((0.0, -0.4, 1.0), (0.05, -0.4, 1.0))
    assert not t.success_now(snap(held, [("object", "left_hand")], hands=close))
    # ... nor while it is slipping out
    assert not t.success_now(snap(held, [("object", "left_hand")], vel={"object": (0, 0, -0.3)}))
    # dropped back onto the box while touching the receiver: not success
    assert not t.success_now(snap(on_box, [("object", "left_hand"), ("object", "box")]))
    # dropped on the table or floor
    low = {"object": (0.0, -0.45, 0.76)}
    assert not t.success_now(snap(low, [("object", "left_hand"), ("object", "table")]))


def test_handover_without_a_handover_is_no_success():
    """The receiver takes the object straight off the box and holds it up: the giver never
    picked it up, so however long it is held this is not a handover."""
    t = SlipperyHandover()
    on_box, held = _handover_states(t)
    mon = TaskMonitor(t)
    mon.update(snap(on_box, [("object", "box")]), 0.0)
    mon.update(snap(on_box, [("object", "box"), ("object", "left_hand")]), 0.5)
    for k in range(10):
        mon.update(snap(held, [("object", "left_hand")]), 1.0 + 0.2 * k)
    assert not mon.pickup and not mon.success
    # the same hold after the giver's pickup is a handover
    mon.update(snap(held, [("object", "right_hand")]), 3.0)
    for k in range(10):
        mon.update(snap(held, [("object", "left_hand")]), 4.0 + 0.2 * k)
    assert mon.pickup and mon.success


# --- block stacking ---------------------------------------------------------------------------

def _stack(h, yellow=(0.1, -0.45), dz=0.0, dx=0.0):
    y = np.array([yellow[0], yellow[1], TABLE_TOP_Z + h])
    return {"yellow_block": y, "red_block": y + [dx, 0, 2 * h + dz],
            "blue_block": y + [dx, 0, 4 * h + dz]}


def test_stacking_detectors():
    t = BlockStacking()
    h = t.HALF
    stacked = _stack(h)
    assert t.success_now(snap(stacked, [("yellow_block", "table"), ("red_block", "yellow_block")]))
    # still held by a hand: not released yet
    assert not t.success_now(snap(stacked, [("red_block", "left_hand")]))
    assert not t.success_now(snap(stacked, [("yellow_block", "right_hand")]))
    # the pile sits on the table beside the yellow block
    beside = dict(stacked, red_block=stacked["yellow_block"] + [0.2, 0, 0],
                  blue_block=stacked["yellow_block"] + [0.2, 0, 2 * h])
    assert not t.success_now(snap(beside))
    # upside down: blue on yellow, red on top (the pile must keep the order it started in)
    flipped = dict(stacked, red_block=stacked["blue_block"], blue_block=stacked["red_block"])
    assert not t.success_now(snap(flipped))
    # one block on yellow, the other fell beside it
    fell = dict(stacked, blue_block=stacked["yellow_block"] + [0.15, 0, 0])
    assert not t.success_now(snap(fell))
    # hanging over the edge
    assert not t.success_now(snap(_stack(h, dx=1.5 * h)))
    # toppling
    assert not t.success_now(snap(stacked, vel={"blue_block": (0.2, 0, 0)}))
    # pickup: both moved blocks lifted off the table
    lifted = dict(stacked, red_block=(-0.1, -0.45, TABLE_TOP_Z + h + 0.1),
                  blue_block=(-0.1, -0.45, TABLE_TOP_Z + 3 * h + 0.1))
    assert t.pickup_now(snap(lifted, [("red_block", "left_hand"), ("blue_block", "right_hand")]))
    resting = dict(stacked, red_block=(-0.1, -0.45, TABLE_TOP_Z + h),
                   blue_block=(-0.1, -0.45, TABLE_TOP_Z + 3 * h))
    assert not t.pickup_now(snap(resting, [("red_block", "table")]))
    # a stacked end state that was never picked up is no success
    mon = TaskMonitor(t)
    for k in range(10):
        mon.update(snap(stacked), 0.2 * k)
    assert not mon.success
    mon.update(snap(lifted, [("red_block", "left_hand"), ("blue_block", "right_hand")]), 3.0)
    for k in range(10):
        mon.update(snap(stacked), 4.0 + 0.2 * k)
    assert mon.pickup and mon.success


def test_stacking_success_in_physics_needs_the_pile_to_stay_put(stacking_sim):
    sim = stacking_sim
    sim.reset("block_stacking", 4)
    assert not sim.success and not sim.pickup
    y, _ = sim.object_poses()["yellow_block"]
    h = BlockStacking.HALF
    sim.set_object_pose("red_block", y + [0, 0, 2 * h + 1e-3])
    sim.set_object_pose("blue_block", y + [0.005, 0, 4 * h + 2e-3])
    sim.monitor.pickup = True  # as if the hands had carried it there
    sim.step(int(0.2 / sim.timestep))
    assert not sim.success  # not yet stable for long enough
    sim.step(int((STABLE_S + 0.1) / sim.timestep))
    assert sim.success
    # knock the top block off: success goes away
    sim.set_object_pose("blue_block", y + [0.25, 0.0, h + 1e-3])
    sim.step(int(0.1 / sim.timestep))
    assert not sim.success


def test_rare_initialisation_turns_the_blocks(stacking_sim):
    sim = stacking_sim
    yaws = []
    for seed in range(4):
        sim.reset("block_stacking", seed, "rare")
        q = sim.object_poses()["blue_block"][1]
        yaws.append(abs(2 * np.arctan2(q[3], q[0])))
        # the pile still stands after settling
        assert sim.object_poses()["blue_block"][0][2] > TABLE_TOP_Z + 3 * BlockStacking.HALF - 0.01
    assert max(yaws) > 0.5
    sim.reset("block_stacking", 0, "default")
    q = sim.object_poses()["blue_block"][1]
    assert abs(2 * np.arctan2(q[3], q[0])) < 0.2
    with pytest.raises(ValueError, match="initialisations"):
        sim.reset("block_stacking", 0, "weird")


# --- wine pouring and steak serving -----------------------------------------------------------

def test_pouring_detectors():
    t = WinePouring()
    z = t.stool_top
    cup = np.array([0.08, -0.45, z])
    bottle = np.array([-0.08, -0.45, z])
    beads_in_cup = {b: cup + [0.0, 0.0, 0.02] for b in t.bead_names()}
    beads_in_bottle = {b: bottle + [0.0, 0.0, 0.05] for b in t.bead_names()}
    standing = [("cup", "stool"), ("bottle", "stool")]
    both = {"cup": cup, "bottle": bottle}
    assert t.success_now(snap({**both, **beads_in_cup}, standing))
    # on the table instead of the stool: put back too
    assert t.success_now(snap({**both, **beads_in_cup}, [("cup", "table"), ("bottle", "table")]))
    # nothing poured
    assert not t.success_now(snap({**both, **beads_in_bottle}, standing))
    # poured beside the cup: spilled on the stool
    spilled = {b: cup + [0.12, 0.0, 0.01] for b in t.bead_names()}
    assert not t.success_now(snap({**both, **spilled}, standing))
    # fewer than half made it in
    names = t.bead_names()
    some = {b: (cup + [0, 0, 0.02] if i < len(names) // 3 else cup + [0.12, 0, 0.01])
            for i, b in enumerate(names)}
    assert not t.success_now(snap({**both, **some}, standing))
    # the bottle lies on its side
    tipped = {"bottle": np.array([0.7071068, 0.7071068, 0.0, 0.0])}
    assert not t.success_now(snap({**both, **beads_in_cup}, standing, quat=tipped))
    # still held
    assert not t.success_now(snap({**both, **beads_in_cup}, [*standing, ("bottle", "right_hand")]))
    # the cup is still in the air (not put back)
    raised = {"cup": cup + [0, 0, 0.15], "bottle": bottle}
    in_raised = {b: raised["cup"] + [0.0, 0.0, 0.02] for b in t.bead_names()}
    assert not t.success_now(snap({**raised, **in_raised}, [("bottle", "stool")]))
    # still sliding
    assert not t.success_now(snap({**both, **beads_in_cup}, standing, vel={"cup": (0.2, 0, 0)}))
    up = {"cup": cup + [0, 0, 0.2], "bottle": bottle + [0, 0, 0.2], **beads_in_bottle}
    assert t.pickup_now(snap(up, [("cup", "left_hand"), ("bottle", "right_hand")]))
    assert not t.pickup_now(snap(up, [("cup", "left_hand")]))


def test_pouring_fails_in_each_remaining_way():
    """The ways a pouring trial ends short that test_pouring_detectors does not cover."""
    t = WinePouring()
    z = t.stool_top
    cup, bottle = np.array([0.08, -0.45, z]), np.array([-0.08, -0.45, z])
    both = {"cup": cup, "bottle": bottle}
    names = t.bead_names()
    in_cup = {b: cup + [0.0, 0.0, 0.02] for b in names}
    standing = [("cup", "stool"), ("bottle", "stool")]
    ok = snap({**both, **in_cup}, standing)
    assert t.success_now(ok)
    # exactly half in the cup is enough, one fewer is not
    half = {b: (cup + [0, 0, 0.02] if i < len(names) // 2 else cup + [0.12, 0, 0.01])
            for i, b in enumerate(names)}
    assert t.success_now(snap({**both, **half}, standing))
    short = {b: (cup + [0, 0, 0.02] if i < len(names) // 2 - 1 else cup + [0.12, 0, 0.01])
             for i, b in enumerate(names)}
    assert not t.success_now(snap({**both, **short}, standing))
    # beads piled above the rim are not in the cup
    heaped = {b: cup + [0.0, 0.0, t.CUP_H + 0.01] for b in names}
    assert not t.success_now(snap({**both, **heaped}, standing))
    # the cup knocked over (its beads counted where they lie, the cup is not upright)
    tipped = {"cup": np.array([0.7071068, 0.0, 0.7071068, 0.0])}
    assert not t.success_now(snap({**both, **in_cup}, standing, quat=tipped))
    # the cup still in the left hand, though standing
    assert not t.success_now(snap({**both, **in_cup}, [*standing, ("cup", "left_hand")]))
    # the bottle dropped to the floor (upright, let go, still: not put back)
    assert not t.success_now(snap({**both, **in_cup}, [("cup", "stool"), ("bottle", "floor")]))
    # the bottle standing on nothing the detector knows (it is still in the air)
    assert not t.success_now(snap({**both, **in_cup}, [("cup", "stool")]))
    # the bottle still rocking after it was put down
    assert not t.success_now(snap({**both, **in_cup}, standing, vel={"bottle": (0, 0, -0.1)}))
    # an end state that was never worked for (no pickup) is no success, however long it lasts
    mon = TaskMonitor(t)
    for k in range(60):
        mon.update(ok, 0.02 * k)
    assert not mon.success
    up = {"cup": cup + [0, 0, 0.1], "bottle": bottle + [0, 0, 0.1],
          **{b: bottle + [0, 0, 0.15] for b in names}}
    mon.update(snap(up, [("cup", "left_hand"), ("bottle", "right_hand")]), 1.3)
    assert mon.pickup
    for k in range(40):
        mon.update(ok, 1.4 + 0.02 * k)
    assert mon.success


def _served_scene() -> tuple[np.ndarray, dict[str, np.ndarray], list[tuple[str, str]]]:
    """The plate, the objects' positions with the steak on the plate, and the tools put down."""
    z = TABLE_TOP_Z
    plate = np.array([-0.05, -0.6, z])
    pos = {"plate": plate, "steak": plate + [0.02, 0, 0.02], "pan": np.array([0.17, -0.45, z]),
           "spatula": np.array([-0.12, -0.45, z])}
    return plate, pos, [("pan", "table"), ("spatula", "table")]


def test_serving_detectors():
    t = SteakServing()
    plate, pos, down = _served_scene()
    held = [("pan", "left_hand"), ("spatula", "right_hand")]
    assert t.success_now(snap(pos, [("steak", "plate"), *down]))
    assert t.success_now(snap(pos, [("steak", "plate"), *held]))  # tools still in the hands
    # still on the spatula
    assert not t.success_now(snap(pos, [("steak", "plate"), ("steak", "spatula"), *down]))
    # still in the pan
    assert not t.success_now(snap(pos, [("steak", "pan"), *down]))
    # on the table beside the plate
    off = dict(pos, steak=plate + [0.3, 0, 0.02])
    assert not t.success_now(snap(off, [("steak", "table"), *down]))
    # on the plate's rim, hanging onto the table
    rim = dict(pos, steak=plate + [0.11, 0, 0.02])
    assert not t.success_now(snap(rim, [("steak", "plate"), ("steak", "table"), *down]))
    # sliding over the plate
    assert not t.success_now(snap(pos, [("steak", "plate"), *down], vel={"steak": (0.3, 0, 0)}))
    # the pan was dropped on the floor
    dropped = [("pan", "floor"), ("spatula", "table")]
    assert not t.success_now(snap(pos, [("steak", "plate"), *dropped]))
    # the spatula is falling (touching nothing, moving)
    falling = [("steak", "plate"), ("pan", "table")]
    assert not t.success_now(snap(pos, falling, vel={"spatula": (0, 0, -1.0)}))
    up = dict(pos, pan=pos["pan"] + [0, 0, 0.15], spatula=pos["spatula"] + [0, 0, 0.15])
    assert t.pickup_now(snap(up, held))
    assert not t.pickup_now(snap(pos, held))


def test_serving_fails_each_way_a_trial_can_end_short():
    """Constructed end states that look nearly served but are not."""
    t = SteakServing()
    plate, pos, down = _served_scene()
    served = [("steak", "plate"), *down]
    assert t.success_now(snap(pos, served))
    # the steak on the plate but still touched: by a hand, by the pan's rim
    for other in ("left_hand", "right_hand", "pan"):
        assert not t.success_now(snap(pos, [*served, ("steak", other)])), other
    # on the plate, but its centre beyond the plate's edge (it would tip off)
    edge = dict(pos, steak=plate + [SteakServing.PLATE_R + 0.01, 0, 0.02])
    assert not t.success_now(snap(edge, served))
    # a tool put down but still sliding, or lying on the floor with the steak served
    for tool in SteakServing.tools:
        assert not t.success_now(snap(pos, served, vel={tool: (0.2, 0, 0)})), tool
        on_floor = [c for c in served if tool not in c] + [(tool, "floor")]
        assert not t.success_now(snap(pos, on_floor)), tool
        # a tool touching nothing (thrown) is neither held nor put down
        assert not t.success_now(snap(pos, [c for c in served if tool not in c])), tool
    # tools put down on the plate or on each other count as put down
    assert t.success_now(snap(pos, [("steak", "plate"), ("pan", "table"), ("spatula", "plate")]))
    assert t.success_now(snap(pos, [("steak", "plate"), ("pan", "table"), ("spatula", "pan")]))
    # the steak never left the pan, the pan was set on the plate: steak touches the pan
    assert not t.success_now(snap(pos, [("steak", "plate"), ("steak", "pan"), ("pan", "plate"),
                                        ("spatula", "table")]))
    # pickup needs both tools in the air at once, each in a hand
    up = dict(pos, pan=pos["pan"] + [0, 0, 0.05], spatula=pos["spatula"] + [0, 0, 0.05])
    assert t.pickup_now(snap(up, [("pan", "left_hand"), ("spatula", "right_hand")]))
    assert not t.pickup_now(snap(dict(pos, spatula=up["spatula"]),
                                 [("pan", "left_hand"), ("spatula", "right_hand")]))
    assert not t.pickup_now(snap(up, [("pan", "left_hand")]))


def test_monitor_latches_pickup_and_needs_success_to_hold():
    t = SlipperyHandover()
    mon = TaskMonitor(t)
    held_by_giver = snap({"object": (0, -0.45, t.box_top + 0.2)}, [("object", "right_hand")])
    on_box = snap({"object": (-0.16, -0.45, t.box_top + t.RADIUS)}, [("object", "box")])
    received = snap({"object": (0, -0.45, t.box_top + 0.2)}, [("object", "left_hand")])
    mon.update(held_by_giver, 0.0)
    mon.update(on_box, 0.1)
    assert mon.pickup and not mon.success  # pickup stays once seen
    mon.update(received, 1.0)
    mon.update(received, 1.0 + STABLE_S / 2)
    assert not mon.success
    mon.update(received, 1.0 + STABLE_S)
    assert mon.success
    mon.update(on_box, 2.0)
    assert not mon.success


# --- every task -------------------------------------------------------------------------------

@pytest.mark.parametrize("task", sorted(TASKS))
def test_seeded_reset_is_deterministic_and_the_scene_stands_still(task):
    sim = Sim(task, 5, camera_height=60, camera_width=80)
    try:
        def run():
            for k in range(100):
                for s in rig.SIDES:
                    sim.set_hand_targets(s, np.full(6, 0.3 * k / 100), normalized=True)
                sim.step(2)
            return ({n: p.copy() for n, (p, _) in sim.object_poses().items()},
                    sim.arm_q("left"), sim.hand_q("right"), sim.touch("left"))
        sim.reset(task, 5)
        first = sim.object_poses()
        a = run()
        sim.reset(task, 5)
        b = run()
        for n in a[0]:
            np.testing.assert_array_equal(a[0][n], b[0][n])
        for x, y in zip(a[1:], b[1:], strict=True):
            np.testing.assert_array_equal(x, y)
        # nothing moved on its own: the objects rest where the randomiser put them
        for n, (p, _) in sim.object_poses().items():
            assert np.linalg.norm(p - first[n][0]) < 0.01, f"{n} drifted"
        assert not sim.pickup and not sim.success
        sim.reset(task, 6)
        other = sim.object_poses()
        assert any(np.linalg.norm(other[n][0] - first[n][0]) > 1e-3 for n in other)
    finally:
        sim.close()


def test_unknown_task_and_bad_seed_are_rejected(stacking_sim):
    with pytest.raises(ValueError, match="unknown task"):
        stacking_sim.reset("juggling", 0)
    with pytest.raises(ValueError, match="seed"):
        stacking_sim.reset("block_stacking", -3)


@pytest.mark.parametrize("seed,init", [(0, "default"), (2, "rare")])
def test_the_scripted_operator_completes_block_stacking_in_process(stacking_sim, seed, init):
    from hato_teleop.inprocess import run_episode

    r = run_episode("block_stacking", seed, init=init, sim=stacking_sim, max_time=25.0)
    assert r.pickup and r.success, r
    s = stacking_sim.snapshot()
    assert s.pos["blue_block"][2] > s.pos["red_block"][2] > s.pos["yellow_block"][2]


def test_beads_stay_in_the_bottle_and_the_cup_holds_what_is_poured_in():
    sim = Sim("wine_pouring", 1, camera_height=60, camera_width=80)
    try:
        task = sim.task
        snap0 = sim.snapshot()
        bottle = snap0.pos["bottle"]
        for b in task.bead_names():  # the reset let them settle: all inside the bottle
            d = snap0.pos[b] - bottle
            assert np.hypot(d[0], d[1]) < task.BOTTLE_R and 0 < d[2] < task.BOTTLE_H
        assert task.beads_in_cup(snap0) == 0
        # drop the beads into the cup from above its rim, one column at a time
        cup = snap0.pos["cup"]
        for i, b in enumerate(task.bead_names()):
            a = 2 * np.pi * i / 6
            sim.set_object_pose(b, cup + [0.018 * np.cos(a), 0.018 * np.sin(a),
                                          task.CUP_H + 0.02 + 0.014 * (i // 6)])
        sim.monitor.pickup = True  # as if bottle and cup had been lifted to pour
        sim.step(int(1.0 / sim.timestep))
        s = sim.snapshot()
        assert task.beads_in_cup(s) == task.N_BEADS
        assert s.up_axis("cup")[2] > 0.99  # still upright
        # ... and with the bottle standing back and the beads in the cup, that is success
        sim.step(int((STABLE_S + 0.1) / sim.timestep))
        assert sim.success
    finally:
        sim.close()


def test_steak_in_the_pan_is_not_served_and_on_the_plate_it_is():
    sim = Sim("steak_serving", 2, camera_height=60, camera_width=80)
    try:
        sim.step(int((STABLE_S + 0.2) / sim.timestep))
        assert not sim.success and sim.snapshot().touching("steak", "pan")
        plate, _ = sim.object_poses()["plate"]
        sim.set_object_pose("steak", plate + [0.01, 0.0, 0.01 + SteakServing.STEAK_HALF[2] + 2e-3])
        sim.monitor.pickup = True  # as if pan and spatula had served it
        sim.step(int((STABLE_S + 0.2) / sim.timestep))
        assert sim.success
    finally:
        sim.close()


def test_serving_tools_lie_with_their_handles_clear_of_the_table():
    """The turner rests on its blade and the pan's handle rises from the rim, so fingers can
    close under both handles; the blade is thin and its neck lifts the handle above the rim."""
    import mujoco

    sim = Sim("steak_serving", 1, camera_height=60, camera_width=80)
    try:
        sim.step(int(1.0 / sim.timestep))
        s = sim.snapshot()
        assert s.up_axis("spatula")[2] > 0.99 and s.touching("spatula", "table")
        m, d = sim.model, sim.data
        for geom in ("spatula_handle", "pan_handle"):
            g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, geom)
            # the middle of the handle, where a hand takes it
            assert d.geom_xpos[g][2] - m.geom_size[g][0] - TABLE_TOP_Z > 0.025, geom
        blade = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "spatula_blade")
        assert 2 * m.geom_size[blade][2] <= 0.002
        assert SteakServing.NECK_RISE - 0.013 > 0.03  # the handle's underside clears the rim
    finally:
        sim.close()


@pytest.mark.parametrize("seed", [0, 3])
def test_the_scripted_operator_completes_the_slippery_handover_in_process(seed):
    from hato_teleop.inprocess import run_episode

    sim = Sim("slippery_handover", seed, camera_height=60, camera_width=80)
    try:
        r = run_episode("slippery_handover", seed, sim=sim, max_time=25.0)
        assert r.pickup and r.success, r
        s = sim.snapshot()
        assert s.touching("object", "left_hand") and not s.touching("object", "right_hand")
        assert sim.touch("left").max() > rig.TOUCH_CONTACT_THRESHOLD  # the receiver feels it
    finally:
        sim.close()


def test_a_divergence_is_an_error_naming_the_body_not_a_silent_reset(tmp_path, monkeypatch):
    from hato_sim.sim import SimulationDiverged

    monkeypatch.chdir(tmp_path)
    sim = Sim("slippery_handover", 0, camera_height=48, camera_width=64)
    try:
        _, v, _ = sim._free_qadr["object"]
        sim.data.qvel[v + 4] = 1e12  # what a blow-up looks like to MuJoCo
        with pytest.raises(SimulationDiverged, match="object_free of body object"):
            sim.step(3)
        assert not (tmp_path / "MUJOCO_LOG.TXT").exists()  # no log file left in the cwd
        sim.reset("slippery_handover", 0)  # a reset brings it back
        sim.step(5)
        assert sim.object_poses()["object"][0][2] > 0.5
    finally:
        sim.close()
