"""hato_drivers: the rig's hardware drivers (UR5e over ur_rtde, Psyonic Ability Hand over serial,
Intel RealSense), serving the same topics as the sim bridge.

Each driver is a ROS-agnostic core (``ur5e``, ``ability_hand``, ``realsense``) tested without the
hardware, and a thin node module (``ur5e_driver``, ``ability_hand_driver``, ``realsense_camera``).
"""
