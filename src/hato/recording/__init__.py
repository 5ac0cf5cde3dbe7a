"""Episode recording: a ROS-agnostic bag writer core and the thin recorder node around it."""

from hato.recording.episode import EpisodeMetadata, read_metadata, write_metadata
from hato.recording.writer import EpisodeWriter, RecordedTopic

__all__ = ["EpisodeMetadata", "EpisodeWriter", "RecordedTopic", "read_metadata", "write_metadata"]
