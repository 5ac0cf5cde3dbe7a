"""The whole MuJoCo rig: kinematics shared with pinocchio, mounting, hands, servos, touch."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hato import rig
from hato.robot import ability_hand
from hato.robot.model import arm_model
from hato_sim import scripted


def test_mujoco_tool_poses_match_pinocchio_over_random_configurations(stacking_sim):
    sim = stacking_sim
    sim.reset("block_stacking", 0)
    rng = np.random.default_rng(42)
    for _ in range(50):
        qs = {s: rng.uniform(rig.ARM_LOWER, rig.ARM_UPPER) for s in rig.SIDES}
        for s in rig.SIDES:
            sim.data.qpos[sim._arm_qadr[s]] = qs[s]
        mujoco.mj_kinematics(sim.model, sim.data)
        for s in rig.SIDES:
            world = sim.base_pose(s) @ arm_model(s).fk(qs[s])
            np.testing.assert_allclose(sim.tool_pose_world(s), world, atol=1e-9, rtol=0)
            np.testing.assert_allclose(sim.eef_pose(s), arm_model(s).fk(qs[s]), atol=1e-9,
                                       rtol=0)


def test_reset_pose_puts_both_hands_above_the_table_in_front_of_the_robot(stacking_sim):
    from hato_sim import layout

    sim = stacking_sim
    sim.reset("block_stacking", 0)
    tx, ty = layout.TABLE_CENTER_XY
    hx, hy, _ = layout.TABLE_HALF
    for s in rig.SIDES:
        np.testing.assert_allclose(sim.arm_q(s), rig.arm_reset_rad(s), atol=1e-6)
        p = sim.palm_position(s)
        assert abs(p[0] - tx) < hx and abs(p[1] - ty) < hy, f"{s} palm {p} is not over the table"
        assert layout.TABLE_TOP_Z + 0.1 < p[2] < layout.TABLE_TOP_Z + 0.5
        assert p[1] < rig.ARM_BASE_XYZ[s][1] - 0.3  # in front (-y) of its base
    # the left arm's hand is on the left arm's side
    assert sim.palm_position("left")[0] > sim.palm_position("right")[0]


def test_hands_are_mirror_images(stacking_sim):
    sim = stacking_sim
    sim.reset("block_stacking", 0)
    m, d = sim.model, sim.data
    def in_hand_frame(side, body):
        h = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}_hand")
        b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}_{body}")
        R = d.xmat[h].reshape(3, 3)
        return R.T @ (d.xpos[b] - d.xpos[h])
    for body in ("index_distal", "pinky_proximal", "thumb_distal", "middle_distal"):
        left, right = in_hand_frame("left", body), in_hand_frame("right", body)
        np.testing.assert_allclose(left, right * [-1, 1, 1], atol=1e-9)
    # thumb and index on the same side, the thumb on +x of the left hand
    assert in_hand_frame("left", "thumb_distal")[0] > 0 > in_hand_frame("right", "thumb_distal")[0]


def test_arm_servo_follows_a_500hz_joint_stream_and_holds_still(stacking_sim):
    sim = stacking_sim
    sim.reset("block_stacking", 1)
    q0 = {s: sim.arm_q(s) for s in rig.SIDES}
    amp = 0.3 * np.array([1.0, -1.0, 1.0, 1.0, 1.0, 1.0])  # shoulders lift: clear of the table
    errs = []
    for k in range(1, 1001):  # 2 s of a 0.5 Hz sine on every joint, streamed at 500 Hz
        t = k * sim.timestep
        for s in rig.SIDES:
            sim.set_arm_targets(s, q0[s] + amp * np.sin(np.pi * t))
        sim.step(1)
        if k > 50:
            errs.append(max(np.abs(sim.arm_q(s) - (q0[s] + amp * np.sin(np.pi * t))).max()
                            for s in rig.SIDES))
    assert max(errs) < 0.01, f"tracking error {max(errs):.4f} rad"
    held = {s: sim.arm_q(s) for s in rig.SIDES}
    sim.step(250)
    for s in rig.SIDES:
        np.testing.assert_allclose(sim.arm_q(s), held[s], atol=2e-3)
        assert np.abs(sim.arm_qd(s)).max() < 0.01


def test_arm_targets_are_rate_limited_and_checked(stacking_sim):
    sim = stacking_sim
    sim.reset("block_stacking", 1)
    q0 = sim.arm_q("left")
    sim.set_arm_targets("left", q0 + 2.0)  # a 2 rad jump
    sim.step(50)  # 0.1 s: at most pi * 0.1 rad of travel
    assert np.abs(sim.arm_q("left") - q0).max() < np.pi * 0.1 + 0.02
    with pytest.raises(ValueError, match="finite"):
        sim.set_arm_targets("left", [0, 0, np.nan, 0, 0, 0])
    with pytest.raises(ValueError, match="6 finite"):
        sim.set_arm_targets("right", np.zeros(5))
    with pytest.raises(ValueError, match="side"):
        sim.set_arm_targets("middle", np.zeros(6))


def test_pip_follows_the_four_bar_coupling_through_motion(stacking_sim):
    sim = stacking_sim
    sim.reset("block_stacking", 2)
    worst, mcp_seen = 0.0, []
    for k in range(750):  # 1.5 s: open -> close -> open
        g = 0.5 - 0.5 * np.cos(2 * np.pi * k / 750)
        for s in rig.SIDES:
            sim.set_hand_targets(s, [g, g, g, g, 0.5, 0.5], normalized=True)
        sim.step(1)
        for s in rig.SIDES:
            mcp = sim.hand_sim_q(s)[:4]
            worst = max(worst, np.abs(sim.pip_q(s) - rig.pip_from_mcp(mcp)).max())
            mcp_seen.append(mcp[0])
    assert max(mcp_seen) > 1.4 and min(mcp_seen) < 0.2  # the fingers really moved
    assert worst < 0.02, f"PIP left the coupling by {worst:.4f} rad"


def test_hand_state_is_in_hardware_units_and_tracks_commands(stacking_sim):
    sim = stacking_sim
    sim.reset("block_stacking", 3)
    target_deg = np.array([60.0, 30.0, 90.0, 10.0, 45.0, 100.0])
    sim.set_hand_targets("right", np.deg2rad(target_deg))
    sim.step(500)
    np.testing.assert_allclose(np.rad2deg(sim.hand_q("right")), target_deg, atol=3.0)
    # the rotator is positive in hardware units and negative on the sim joint
    assert sim.hand_q("right")[5] > 0 > sim.hand_sim_q("right")[5]
    # below the 5 degree floor the hand is commanded to the floor
    sim.set_hand_targets("right", np.zeros(6))
    sim.step(500)
    np.testing.assert_allclose(np.rad2deg(sim.hand_q("right")), 5.0, atol=2.0)
    with pytest.raises(ValueError, match="finite"):
        sim.set_hand_targets("left", [0, 0, 0, 0, np.inf, 0])


def test_hardware_and_sim_hand_maps_are_inverse():
    hw = np.deg2rad(np.array([0.0, 55.0, 110.0, 20.0, 90.0, 120.0]))
    sim = ability_hand.hardware_rad_to_sim(hw)
    np.testing.assert_allclose(ability_hand.sim_to_hardware_rad(sim), hw, atol=1e-12)
    lo, hi = rig.SIM_MCP_RANGE
    np.testing.assert_allclose(sim[[0, 2, 4, 5]], [lo, hi, rig.SIM_THUMB_FLEXOR_RANGE[1],
                                                   rig.SIM_THUMB_ROTATOR_RANGE[0]], atol=1e-12)


def test_touch_idles_in_free_space_and_reads_contact_when_a_fingertip_presses_a_block(
        stacking_sim):
    sim = stacking_sim
    sim.reset("block_stacking", 0)
    for _ in range(5):
        sim.step(20)
        for s in rig.SIDES:
            t = sim.touch(s)
            assert t.dtype == np.uint16 and t.shape == (30,)
            assert t.min() >= rig.TOUCH_IDLE_RANGE[0] and t.max() <= rig.TOUCH_IDLE_RANGE[1]
    # Fingers straight down over the yellow block, then lower the hand until the tips press it.
    p, _ = sim.object_poses()["yellow_block"]
    top = p[2] + 0.035
    palm = np.array([1.0, 0.0, 0.0])
    for z, dur in ((0.25, 2.0), (0.21, 0.5), (0.195, 0.5), (0.185, 0.5)):
        q = scripted.reach(sim, "left", scripted.look_down_pose(p + [0, 0, top - p[2] + z], palm))
        scripted.move_arm(sim, "left", q, dur)
        sim.step(50)
        if sim.touch("left").max() > 1000:
            break
    t = sim.touch("left").reshape(5, 6)
    assert t.max() > rig.TOUCH_CONTACT_THRESHOLD
    pressed = np.argmax(t.max(axis=1))
    assert rig.FINGERS[pressed] in ("index", "middle", "ring", "pinky")
    # the other hand, in free space, still reads idle
    assert sim.touch("right").max() <= rig.TOUCH_IDLE_RANGE[1]


def test_cameras_render_colour_and_metric_depth(stacking_sim):
    from hato_sim import layout

    sim = stacking_sim
    sim.reset("block_stacking", 0)
    h, w = 120, 160
    for cam in rig.CAMERAS:
        rgb, depth = sim.render(cam, h, w)
        assert rgb.shape == (h, w, 3) and rgb.dtype == np.uint8
        assert depth.shape == (h, w) and depth.dtype == np.uint16
        assert rgb.std() > 10  # not a blank frame
    # The head camera's optical axis meets the table top: the centre pixel reads that distance
    # (z16 depth is along the optical axis).
    rgb, depth = sim.render("head", h, w)
    p, t = layout.HEAD_CAMERA_POS, layout.HEAD_CAMERA_TARGET
    axis = (t - p) / np.linalg.norm(t - p)
    expected = (layout.TABLE_TOP_Z - p[2]) / axis[2]
    centre = depth[h // 2 - 1:h // 2 + 1, w // 2 - 1:w // 2 + 1].mean() / 1000.0
    assert abs(centre - expected) < 0.01
    # The wrist cameras see their own hand close by.
    _, d = sim.render("left_wrist", h, w)
    assert 0 < np.percentile(d[d > 0], 5) < 200
    K = sim.camera_intrinsics("head", h, w)
    assert K[0, 2] == w / 2 and K[1, 2] == h / 2 and K[0, 0] == K[1, 1] > 0
    with pytest.raises(ValueError, match="unknown camera"):
        sim.render("tail")


def test_hand_velocity_is_the_rate_of_the_hardware_position(stacking_sim):
    sim = stacking_sim
    sim.reset("block_stacking", 0)
    sim.set_hand_targets("left", [0.8, 0.8, 0.8, 0.8, 0.9, 0.9], normalized=True)
    sim.step(40)
    q0, v = sim.hand_q("left"), sim.hand_qd("left")
    sim.step(1)
    np.testing.assert_allclose((sim.hand_q("left") - q0) / sim.timestep, v, rtol=0.1, atol=0.05)
    assert v[:4].min() > 0.5 and v[5] > 0.5  # closing, rotator positive in hardware units


def test_sim_view_writes_colour_and_depth_pngs_of_every_camera(tmp_path):
    import argparse

    import cv2

    from hato_sim import cli

    parser = argparse.ArgumentParser()
    cli.register(parser.add_subparsers())
    args = parser.parse_args(["sim", "view", "--task", "slippery_handover", "--seed", "2",
                              "--out", str(tmp_path), "--height", "96", "--width", "128"])
    assert args.func(args) == 0
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == sorted(f"slippery_handover_2_{c}_{k}.png" for c in rig.CAMERAS
                           for k in ("color", "depth"))
    img = cv2.imread(str(tmp_path / "slippery_handover_2_head_color.png"))
    assert img.shape == (96, 128, 3) and img.std() > 10
    bad = parser.parse_args(["sim", "view", "--task", "juggling", "--out", str(tmp_path)])
    assert bad.func(bad) == 2


def test_hands_collide_with_each_other_and_the_other_arm_only():
    import mujoco
    from hato_sim.sim import Sim

    from hato_sim import scene

    sim = Sim("block_stacking", 0, camera_height=48, camera_width=64)
    try:
        m = sim.model

        def collide(g1: int, g2: int) -> bool:
            return bool(m.geom_contype[g1] & m.geom_conaffinity[g2]
                        or m.geom_contype[g2] & m.geom_conaffinity[g1])

        parts: dict[str, list[int]] = {}
        for g in range(m.ngeom):
            p = scene.robot_part(m, int(m.geom_bodyid[g]))
            if p is not None and m.geom_contype[g]:
                parts.setdefault(p, []).append(g)
        assert set(parts) == {"left_hand", "right_hand", "left_arm", "right_arm"}

        def any_pair(a: str, b: str) -> bool:
            return any(collide(x, y) for x in parts[a] for y in parts[b] if x != y)

        assert any_pair("left_hand", "right_hand")
        assert any_pair("left_hand", "right_arm") and any_pair("right_hand", "left_arm")
        for a, b in (("left_hand", "left_hand"), ("left_hand", "left_arm"),
                     ("right_hand", "right_arm"), ("left_arm", "right_arm")):
            assert not any_pair(a, b), (a, b)
        table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table_top")
        red = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "red_block_geom")
        for p in parts.values():  # every robot part still touches the world and the objects
            assert all(collide(g, table) and collide(g, red) for g in p)
        # at the reset poses the hands are apart
        sim.reset("block_stacking", 0)
        sim.step(10)
        assert frozenset(("left_hand", "right_hand")) not in sim.contacts()
    finally:
        sim.close()


def _thumb_pad_end(thumb: str, side: str, rotator: float, flexor: float,
                   site: int = 4) -> np.ndarray:
    """The thumb pad's last touch site in the hand frame (what bench/bottle_grasp.py's reach
    measures), for sim joint angles, on a bare hand model."""
    from hato.robot import ability_hand

    xml = (f"<mujoco><worldbody>{ability_hand.hand_mjcf_body(side, thumb=thumb)}</worldbody>"
           f"<equality>{ability_hand.hand_equalities(side)}</equality></mujoco>")
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    d.joint(f"{side}_hand_thumb_rotator").qpos = rotator
    d.joint(f"{side}_hand_thumb_flexor").qpos = flexor
    mujoco.mj_kinematics(m, d)
    return d.site(f"{side}_thumb_touch{site}").xpos.copy()


def test_psyonic_thumb_is_mirrored_and_reaches_round_a_bottle():
    """Psyonic's thumb chain: the left hand is the right one mirrored in x, and in opposition
    its pad gets further in front of the palm than the rig's thumb (past a 7.6 cm bottle's far
    side, 7.6 cm out from the pad)."""
    from hato.robot import ability_hand

    for rot, flex in ((0.0, 0.0), (-1.0, 0.0), (-1.8, 0.6)):
        # (the two columns of touch sites swap sides in the mirror image)
        left = _thumb_pad_end("psyonic", "left", rot, flex, site=4)
        right = _thumb_pad_end("psyonic", "right", rot, flex, site=5)
        np.testing.assert_allclose(left, right * [-1.0, 1.0, 1.0], atol=1e-9)

    def reach(thumb: str) -> float:
        grid = np.linspace(0.0, 1.0, 11)
        lo, hi = rig.SIM_THUMB_ROTATOR_RANGE
        flo, fhi = rig.SIM_THUMB_FLEXOR_RANGE
        return max(_thumb_pad_end(thumb, "right", hi + a * (lo - hi), flo + b * (fhi - flo))[1]
                   for a in grid for b in grid) - ability_hand.PALM_PAD_Y

    assert reach("psyonic") > 0.076 > reach("ability")
    with pytest.raises(ValueError, match="thumb must be one of"):
        ability_hand.hand_mjcf_body("right", thumb="human")


def test_the_sim_builds_either_thumb_model_and_names_a_bad_one():
    from hato_sim.sim import Sim

    sim = Sim("wine_pouring", 0, camera_height=24, camera_width=32, thumb="psyonic")
    try:
        assert sim.thumb == "psyonic"
        # Psyonic's chain has a metacarpal capsule that the earlier thumb does not.
        assert mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_GEOM,
                                 "right_thumb_metacarpal") >= 0
    finally:
        sim.close()
    earlier = Sim("wine_pouring", 0, camera_height=24, camera_width=32, thumb="ability")
    try:
        assert mujoco.mj_name2id(earlier.model, mujoco.mjtObj.mjOBJ_GEOM,
                                 "right_thumb_metacarpal") < 0
    finally:
        earlier.close()
    with pytest.raises(ValueError, match="thumb must be one of"):
        Sim("wine_pouring", 0, camera_height=24, camera_width=32, thumb="human")
