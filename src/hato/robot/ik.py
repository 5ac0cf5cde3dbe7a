"""Inverse kinematics of one UR5e, on the pinocchio model shared with the simulation.

The one IK of the project: teleop, the scripted operator and the sim tools all use it. Teleop
asks for a new flange pose every control step, a few millimetres from the last one, so the solver
is a damped-least-squares Newton iteration warm-started from the current joints: it converges in
two or three iterations. Joint limits are enforced at every iteration (the iterate is clipped into
[lower, upper]); a solve that does not reach the position and orientation tolerances within the
iteration cap reports failure, and the caller keeps its last command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hato.robot.model import ArmModel, arm_model

try:  # numpy's gufunc without the wrapper: a 6x6 solve in ~3 us instead of ~15 us
    from numpy.linalg._umath_linalg import solve1 as _solve
except ImportError:  # pragma: no cover - other numpy layouts
    _solve = np.linalg.solve


@dataclass
class IKResult:
    q: np.ndarray
    success: bool
    iterations: int
    pos_err: float  # m
    rot_err: float  # rad
    reason: str = ""


class ArmIK:
    """Damped least squares IK (and a first-order delta step) for one arm."""

    def __init__(self, side: str | ArmModel, pos_tol: float = 1e-4, rot_tol: float = 1e-3,
                 max_iters: int = 30, damping: float = 1e-3, max_step: float = 0.5,
                 lower: np.ndarray | None = None, upper: np.ndarray | None = None):
        self.arm = arm_model(side) if isinstance(side, str) else side
        self.model = self.arm.model
        self.data = self.model.createData()  # own data: the solver never disturbs other users
        self.fid = self.arm.tool_frame_id
        self.joint_id = self.model.frames[self.fid].parentJoint
        for name, v in (("pos_tol", pos_tol), ("rot_tol", rot_tol), ("damping", damping),
                        ("max_step", max_step)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v}")
        if int(max_iters) < 1:
            raise ValueError(f"max_iters must be >= 1, got {max_iters}")
        self.pos_tol, self.rot_tol = float(pos_tol), float(rot_tol)
        self.max_iters = int(max_iters)
        self.damping2 = float(damping) ** 2
        self.max_step = float(max_step)
        self.lower = np.array(self.arm.lower if lower is None else lower, dtype=float)
        self.upper = np.array(self.arm.upper if upper is None else upper, dtype=float)
        if self.lower.shape != (6,) or self.upper.shape != (6,) or np.any(self.lower >= self.upper):
            raise ValueError("joint limits must be 6 values each with lower < upper")
        if np.any(self.lower < self.arm.lower - 1e-9) or np.any(self.upper > self.arm.upper + 1e-9):
            raise ValueError("joint limits must lie inside the arm's own limits")
        self._eye3 = np.eye(3)
        self._damp = self.damping2 * np.eye(6)

    def _error(self, q: np.ndarray, target: pin.SE3) -> tuple[np.ndarray, np.ndarray]:
        """Local-frame twist error (6,) from the flange to the target, and its Jacobian."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data, q)  # also runs forward kinematics
        pin.updateFramePlacement(model, data, self.fid)
        current = data.oMf[self.fid]
        err = pin.log6(current.actInv(target)).vector
        jac = pin.getFrameJacobian(model, data, self.fid, pin.LOCAL)
        return err, jac

    def _step(self, err: np.ndarray, jac: np.ndarray) -> np.ndarray:
        jjt = jac @ jac.T + self._damp
        dq = jac.T @ _solve(jjt, err)
        n2 = float(dq @ dq)
        if n2 > self.max_step * self.max_step:  # a long step far from the target: shorten it
            dq *= self.max_step / math.sqrt(n2)
        return dq

    def solve(self, target: np.ndarray, q_seed: np.ndarray) -> IKResult:
        """Joints that put the flange at ``target`` (4x4, base frame), starting from ``q_seed``."""
        target = np.asarray(target, dtype=float)
        q = np.asarray(q_seed, dtype=float).reshape(-1)
        # One sum detects any NaN/inf in either input (cheaper than isfinite on each).
        if target.shape != (4, 4) or not math.isfinite(float(target.sum())):
            return IKResult(q.copy(), False, 0, math.inf, math.inf, "target is not a finite 4x4")
        if q.shape != (6,) or not math.isfinite(float(q.sum())):
            return IKResult(np.zeros(6), False, 0, math.inf, math.inf, "seed is not 6 finite values")
        rot = target[:3, :3]
        if float(np.abs(rot @ rot.T - self._eye3).max()) > 1e-6:
            return IKResult(q.copy(), False, 0, math.inf, math.inf, "target rotation invalid")
        tgt = pin.SE3(rot, target[:3, 3])
        model, data, fid = self.model, self.data, self.fid
        lo, hi, damp, step2 = self.lower, self.upper, self._damp, self.max_step * self.max_step
        pt2, rt2 = self.pos_tol * self.pos_tol, self.rot_tol * self.rot_tol
        local, jjacs, ufp, gfj, log6 = (pin.LOCAL, pin.computeJointJacobians,
                                        pin.updateFramePlacement, pin.getFrameJacobian, pin.log6)
        q = np.minimum(np.maximum(q, lo), hi)
        pe2 = re2 = math.inf
        for it in range(self.max_iters + 1):
            jjacs(model, data, q)  # also runs forward kinematics
            ufp(model, data, fid)
            m = log6(data.oMf[fid].actInv(tgt))  # twist to the target, flange frame
            ev, ew = m.linear, m.angular
            pe2, re2 = float(ev @ ev), float(ew @ ew)
            if pe2 < pt2 and re2 < rt2:
                return IKResult(q, True, it, math.sqrt(pe2), math.sqrt(re2))
            if it == self.max_iters:
                break
            jac = gfj(model, data, fid, local)
            dq = jac.T @ _solve(jac @ jac.T + damp, m.vector)
            n2 = float(dq @ dq)
            if n2 > step2:  # a long step far from the target: shorten it
                dq *= math.sqrt(step2 / n2)
            q = np.minimum(np.maximum(q + dq, lo), hi)
        pe, re = math.sqrt(pe2), math.sqrt(re2)
        return IKResult(q, False, self.max_iters, pe, re, "did not converge")

    def delta(self, target: np.ndarray, q_current: np.ndarray, gain: float = 1.0) -> np.ndarray:
        """First-order mapping: one damped Jacobian step from ``q_current`` toward ``target``."""
        target = np.asarray(target, dtype=float)
        q = np.asarray(q_current, dtype=float).reshape(-1)
        err, jac = self._error(q, pin.SE3(target[:3, :3], target[:3, 3]))
        return np.clip(q + gain * self._step(err, jac), self.lower, self.upper)

    def fk(self, q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMf[self.fid].homogeneous.copy()
