"""The simulated rig obeys the real rig's limits whatever it is sent: arm joints never faster than
their rated speed nor outside their range, hand joints never outside theirs."""

from __future__ import annotations

import mujoco
import numpy as np

from hato import rig

TOL = 1e-9


def _arm_run(sim, side, targets, steps=600, every=5):
    """Stream ``targets(k)`` every ``every`` physics steps; the fastest joint speed seen (from
    reported velocities and from the motion over each step) and the joint trajectory."""
    prev = sim.arm_q(side)
    fastest, qs = 0.0, []
    for k in range(steps):
        if k % every == 0:
            sim.set_arm_targets(side, targets(k))
        sim.step(1)
        q = sim.arm_q(side)
        fastest = max(fastest, float(np.max(np.abs(q - prev))) / sim.timestep,
                      float(np.max(np.abs(sim.arm_qd(side)))))
        prev = q
        qs.append(q)
    return fastest, np.array(qs)


def test_far_off_arm_targets_never_exceed_the_rated_joint_speed(stacking_sim):
    sim = stacking_sim
    vmax = float(rig.ARM_MAX_VELOCITY.max())
    for side in rig.SIDES:
        sim.reset("block_stacking", 2)
        q0 = sim.arm_q(side)
        one_rad = q0 + np.eye(rig.ARM_DOF)[1] * 1.0
        cases = {
            "finite 1e9": lambda k: np.full(rig.ARM_DOF, 1e9),
            "1 rad step": lambda k, t=one_rad: t,
            "alternating 1 rad": lambda k, q0=q0: q0 + (1.0 if (k // 60) % 2 else -1.0),
        }
        for what, targets in cases.items():
            sim.reset("block_stacking", 2)
            fastest, _ = _arm_run(sim, side, targets)
            assert fastest <= vmax + TOL, f"{side} arm, {what}: {fastest:.3f} rad/s"


def test_arm_joints_never_leave_their_range(stacking_sim):
    sim = stacking_sim
    sim.reset("block_stacking", 3)
    side = "right"  # its reset shoulder_pan is -270 degrees, 1.57 rad from the -360 limit
    q0 = sim.arm_q(side)
    beyond = q0.copy()
    beyond[0] = -100.0  # clipped to -2 pi, then slammed into at full speed
    _, qs = _arm_run(sim, side, lambda k: beyond, steps=800)
    assert qs[:, 0].min() >= rig.ARM_LOWER[0] - TOL
    assert qs[-1, 0] < rig.ARM_LOWER[0] + 0.01  # it did get there


def test_hand_joints_never_leave_their_range_when_slammed(stacking_sim):
    sim = stacking_sim
    m = sim.model
    for side in rig.SIDES:
        names = [*rig.hand_joint_names(side), *(f"{side}_hand_{f}_pip" for f in rig.FINGERS[:4])]
        ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
        lo, hi = m.jnt_range[ids, 0], m.jnt_range[ids, 1]
        adr = m.jnt_qposadr[ids]
        top, bottom = np.deg2rad(rig.HAND_UPPER_DEG), np.zeros(rig.HAND_DOF)
        for period in (25, 100):  # ends of the range, 50 ms and 200 ms apart
            sim.reset("block_stacking", 4)
            worst = 0.0
            for k in range(1200):
                if k % period == 0:
                    sim.set_hand_targets(side, top if (k // period) % 2 else bottom)
                sim.step(1)
                q = sim.data.qpos[adr]
                worst = max(worst, float(np.max(np.maximum(lo - q, q - hi))))
            assert worst <= TOL, f"{side} hand out of range by {np.rad2deg(worst):.2f} deg"


def _episode(sim, start_time: float) -> tuple[np.ndarray, list[int]]:
    """Seed 3 of the handover, started at simulated time ``start_time``, under a command
    stream that moves both arms and closes the hands: every physics step's joint positions,
    and the steps the task's detectors ran at."""
    sim.data.time = start_time  # the sim bridge's clock runs on across episodes
    sim.reset("slippery_handover", 3)
    q0 = {s: sim.arm_q(s) for s in rig.SIDES}
    qpos, detected, update = [], [], sim.monitor.update
    for k in range(600):
        sim.monitor.update = lambda snap, t, k=k: (detected.append(k), update(snap, t))
        if k % 5 == 0:
            for i, s in enumerate(rig.SIDES):
                wave = 0.2 * np.sin(0.01 * k + i) * np.eye(rig.ARM_DOF)[1 + i]
                sim.set_arm_targets(s, q0[s] + wave)
                sim.set_hand_targets(s, np.full(rig.HAND_DOF, min(1.0, k / 400)),
                                     normalized=True)
        sim.step(1)
        qpos.append(sim.data.qpos.copy())
    return np.array(qpos), detected


def test_an_episode_is_the_same_whatever_time_it_starts_at():
    """On the lockstep clock a rerun of a seed must repeat bit for bit, however long the sim
    ran before the episode: the servo and the detectors count the episode's own steps."""
    from hato_sim.sim import DETECT_HZ, Sim

    sim = Sim("slippery_handover", 0, camera_height=48, camera_width=64)
    try:
        early, early_detected = _episode(sim, 0.4)
        late, late_detected = _episode(sim, 1000.0)
        assert np.array_equal(early, late), float(np.max(np.abs(early - late)))
        assert late_detected == early_detected
        every = round(1 / (DETECT_HZ * sim.timestep))
        assert early_detected == list(range(every - 1, 600, every))
        assert sim.time == 600 * sim.timestep
    finally:
        sim.close()
