"""Where things stand in the simulated lab (world frame, metres).

The world frame is the rig's common frame (hato.rig.ARM_BASE_XYZ/YAW): z up, the floor at z = 0,
the robot looks along -y (the direction the authors' reset poses reach towards), the left arm is
on +x.
"""

from __future__ import annotations

import numpy as np

TABLE_TOP_Z = 0.75
TABLE_HALF = (0.80, 0.42, 0.02)
TABLE_CENTER_XY = (0.0, -0.50)
# The arms stand on a riser at the back edge of the table.
RISER_HALF = (0.40, 0.12, 0.075)
RISER_CENTER_XY = (0.0, 0.02)
# Task objects are laid out around this point on the table.
WORKSPACE_CENTER = np.array([0.0, -0.45])
# The fixed third-view ("head") camera: behind and above the arms, looking at the workspace.
HEAD_CAMERA_POS = np.array([0.0, 0.40, 1.85])
HEAD_CAMERA_TARGET = np.array([0.0, -0.52, 0.76])
HEAD_CAMERA_FOVY = 58.0
WRIST_CAMERA_FOVY = 58.0
