"""Intel RealSense: frames to messages, and the device by serial number."""
