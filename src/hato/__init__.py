"""hato: the HATO bimanual visuotactile system as a ROS 2 node graph.

The shared library: the graph runtime (`hato.graph`), the rig description (`hato.rig`), the topic
table (`hato.topics`), the robot model (`hato.robot`), recording and datasets (`hato.data`) and the
`hato` command line (`hato.cli`).
"""

__version__ = "0.1.0"
