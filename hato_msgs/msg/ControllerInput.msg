# Buttons and analog inputs of one Meta Quest controller, as the oculus_reader app streams them.
# The pose travels separately as geometry_msgs/PoseStamped on /quest/<side>/pose.
std_msgs/Header header

# Index trigger, 0 (released) .. 1 (fully pressed). Above 0.5 engages the arm (the clutch).
float32 trigger
# Hand grip, 0 .. 1. Drives the four non-thumb fingers.
float32 grip
# Thumbstick x (right positive), y (up positive), each -1 .. 1. Drives the thumb.
float32[2] thumbstick

# Digital buttons. primary = A (right) / X (left); secondary = B (right) / Y (left).
bool primary_button
bool secondary_button
bool thumbstick_pressed
bool thumb_rest_touched
bool trigger_pressed
bool grip_pressed
