# The touch sensors of one Ability Hand: 5 fingers x 6 sensors, finger-major.
# Finger order: index, middle, ring, pinky, thumb. Values are raw 12-bit readings (0 .. 4095):
# about 200-400 idle, above 1000 on a firm contact.
std_msgs/Header header

string[] finger_names
uint8 sensors_per_finger
uint16[] values
