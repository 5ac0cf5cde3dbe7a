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
# Camera images, in the order of camera_names: colour (rgb8) and depth (16UC1, mm); either list
# is empty when not used, and an empty (0x0) image stands for a camera it does not use.
string[] camera_names
sensor_msgs/Image[] color
sensor_msgs/Image[] depth
# Inpainting: the actions already committed for steps step .. step + prefix_length - 1 (rows of
# 24, hato.rig.ACTION_LAYOUT, real units), which the predicted chunk must start with. Empty when
# the policy node does not ask for it.
uint32 prefix_length
float32[] prefix
