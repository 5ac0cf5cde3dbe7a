"""The pinocchio arm model (used by IK) is UR's standard DH kinematics, for both arms."""

import numpy as np
import pinocchio as pin
import pytest

from hato import rig
from hato.robot.model import arm_model
from hato.robot.ur5e import DH_A, DH_ALPHA, DH_D, dh_fk


def test_dh_parameters_are_the_ur5e():
    np.testing.assert_allclose(DH_D, [0.1625, 0, 0, 0.1333, 0.0997, 0.0996])
    np.testing.assert_allclose(DH_A, [0, -0.425, -0.3922, 0, 0, 0])
    np.testing.assert_allclose(DH_ALPHA, np.array([1, 0, 0, 1, -1, 0]) * np.pi / 2)


@pytest.mark.parametrize("side", rig.SIDES)
def test_pinocchio_fk_matches_dh_formula(side):
    m = arm_model(side)
    assert m.joint_names == rig.arm_joint_names(side)
    rng = np.random.default_rng(0 if side == "left" else 1)
    for _ in range(200):
        q = rng.uniform(m.lower, m.upper)
        np.testing.assert_allclose(m.fk(q), dh_fk(q), atol=1e-9, rtol=0)


def test_zero_pose_is_ur_dh_zero():
    # At zero the UR5e is stretched out along -x of its base with the flange pointing down -y ...
    T = arm_model("left").fk(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [-0.425 - 0.3922, -0.1333 - 0.0996, 0.1625 - 0.0997],
                               atol=1e-12)


@pytest.mark.parametrize("side", rig.SIDES)
def test_jacobian_matches_finite_differences(side):
    m = arm_model(side)
    rng = np.random.default_rng(5)
    q = rng.uniform(-np.pi, np.pi, 6)
    J = m.jacobian(q)
    eps = 1e-6
    T0 = m.fk(q)
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = eps
        T1 = m.fk(q + dq)
        v = (T1[:3, 3] - T0[:3, 3]) / eps
        w = pin.log3(T1[:3, :3] @ T0[:3, :3].T) / eps
        np.testing.assert_allclose(J[:3, k], v, atol=1e-5)
        np.testing.assert_allclose(J[3:, k], w, atol=1e-5)


def test_bad_joint_vectors_are_rejected():
    m = arm_model("right")
    with pytest.raises(ValueError, match="6 joint values"):
        m.fk(np.zeros(5))
    with pytest.raises(ValueError, match="not finite"):
        m.fk(np.array([0, 0, np.nan, 0, 0, 0]))
