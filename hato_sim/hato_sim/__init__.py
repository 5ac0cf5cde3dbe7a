"""hato_sim: the MuJoCo twin of the HATO rig (two UR5e arms, two Ability Hands, three RGB-D
cameras), the four paper tasks, and the sim bridge node that speaks the drivers' topics.

``hato_sim.sim.Sim`` is the simulator without middleware; ``hato_sim.sim_bridge`` wraps it in a
node; ``hato_sim.scripted`` holds scripted motions for tests and tools (the task operators are
in hato_teleop.scripted).
"""

import os as _os

# Offscreen rendering without a display or a GPU: EGL (Mesa) unless the user chose a backend.
# MuJoCo reads this when it is first imported, so it is set before any hato_sim module loads it.
_os.environ.setdefault("MUJOCO_GL", "egl")
