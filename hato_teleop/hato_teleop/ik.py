"""Teleop's IK: the project's one arm IK (hato.robot.ik) and the command limiter on its output."""

from __future__ import annotations

import numpy as np

from hato.robot.ik import ArmIK, IKResult

__all__ = ["ArmIK", "IKResult", "limit_command"]


def limit_command(q_cmd: np.ndarray, q_prev: np.ndarray, max_velocity: np.ndarray | float,
                  dt: float, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Clip a joint command to the limits and to ``max_velocity * dt`` from the previous one."""
    step = np.asarray(max_velocity, dtype=float) * dt
    q = np.minimum(np.maximum(q_cmd, q_prev - step), q_prev + step)
    return np.minimum(np.maximum(q, lower), upper)
