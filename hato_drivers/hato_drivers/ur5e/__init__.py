"""UR5e over ur_rtde: the servo loop, its limits and watchdog."""
