"""Pinocchio model of one UR5e arm, parsed from the same MJCF text the MuJoCo scene embeds.

IK and teleop work in the arm's base frame (the frame the real UR controller reports poses in), so
the model holds one arm with its base at the origin.
"""

from __future__ import annotations

import functools
import os
import tempfile

import numpy as np
import pinocchio as pin

from hato import rig
from hato.robot.ur5e import arm_mjcf_body


def arm_mjcf_document(side: str) -> str:
    """A standalone MJCF document of one arm at the origin.

    pinocchio drops the pose of a top-level worldbody body, so the arm sits inside an identity
    root body.
    """
    return (
        f'<mujoco model="{side}_ur5e">\n<compiler angle="radian"/>\n<worldbody>\n'
        f'<body name="{side}_arm_root">\n{arm_mjcf_body(side)}\n</body>\n'
        "</worldbody>\n</mujoco>\n"
    )


class ArmModel:
    """Forward kinematics and Jacobian of one arm's flange (``{side}_tool0``) in its base frame."""

    def __init__(self, side: str):
        rig.check_side(side)
        self.side = side
        fd, path = tempfile.mkstemp(suffix=".xml", prefix=f"hato_{side}_ur5e_")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(arm_mjcf_document(side))
            self.model: pin.Model = pin.buildModelFromMJCF(path)
        finally:
            os.unlink(path)
        self.data: pin.Data = self.model.createData()
        self.joint_names: list[str] = rig.arm_joint_names(side)
        model_joints = [self.model.names[i] for i in range(1, self.model.njoints)]
        if model_joints != self.joint_names:
            raise RuntimeError(f"arm model joints {model_joints} differ from {self.joint_names}")
        if self.model.nq != rig.ARM_DOF:
            raise RuntimeError(f"arm model has nq={self.model.nq}, expected {rig.ARM_DOF}")
        name = f"{side}_tool0"
        if not self.model.existFrame(name):
            raise RuntimeError(f"arm model has no frame {name!r}")
        self.tool_frame_id: int = self.model.getFrameId(name)
        self.lower: np.ndarray = np.array(rig.ARM_LOWER, dtype=float)
        self.upper: np.ndarray = np.array(rig.ARM_UPPER, dtype=float)

    def _check_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (rig.ARM_DOF,):
            raise ValueError(f"{self.side} arm needs {rig.ARM_DOF} joint values, got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"{self.side} arm joint values are not finite: {q}")
        return q

    def fk(self, q: np.ndarray) -> np.ndarray:
        """4x4 flange pose in the arm base frame."""
        q = self._check_q(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.tool_frame_id].homogeneous.copy()

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """6x6 flange Jacobian, LOCAL_WORLD_ALIGNED (base-frame axes at the flange), rows [v; w]."""
        q = self._check_q(q)
        return pin.computeFrameJacobian(
            self.model, self.data, q, self.tool_frame_id, pin.LOCAL_WORLD_ALIGNED
        ).copy()


@functools.cache
def arm_model(side: str) -> ArmModel:
    """The (cached) pinocchio model of one arm."""
    return ArmModel(side)
