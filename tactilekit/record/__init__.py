"""Episode recordings: MCAP files with Foxglove schemas, viewable in Foxglove."""

from .reader import Recording, decode_point_cloud, read_recording
from .writer import Recorder

__all__ = ["Recorder", "Recording", "decode_point_cloud", "read_recording"]
