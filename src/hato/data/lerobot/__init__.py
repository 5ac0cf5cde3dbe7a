"""Export of a built hato dataset to the LeRobot v3.0 format (no ROS needed)."""

from hato.data.lerobot.writer import ExportConfig, ExportReport, export_lerobot

__all__ = ["ExportConfig", "ExportReport", "export_lerobot"]
