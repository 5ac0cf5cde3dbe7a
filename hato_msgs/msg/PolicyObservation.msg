# One synchronised observation for a policy, tagged with its control step. Sent by the policy node
# to an inference server that may run on another machine.
std_msgs/Header header

uint64 step
# End-effector poses: per arm translation (m) + axis-angle (rad), left then right (12).
float32[] eef_pose
# Hand joint positions in degrees, left then right, hardware order (12).
float32[] hand_joints
# Arm joint positions in radians, left then right (12).
float32[] arm_joints
# Raw touch readings, left then right, finger-major (60).
float32[] touch
# Camera images, in the order of camera_names; colour (rgb8) and optionally depth (16UC1, mm).
string[] camera_names
sensor_msgs/Image[] color
sensor_msgs/Image[] depth
