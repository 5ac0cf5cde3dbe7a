"""The exception the C extension raises (rclpy._rclpy_pybind11.RCLError)."""


class RCLError(RuntimeError):
    pass


class InvalidHandle(RuntimeError):
    pass
