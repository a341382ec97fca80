"""Dataset readers behind the ``Sequence`` protocol, a registry, and format detection.

Formats: ``moana`` (also the simulator's), ``pohang`` (Pohang Canal), ``rosbag`` (ROS1/ROS2 via
rosbags), ``folder`` (plain folder of timestamped images). ``open_sequence(path)`` detects the
format; ``format=`` or the config's ``dataset.format`` forces one.
"""

from .info import summarize
from .registry import FORMATS, guess_format, open_sequence, register_format

__all__ = ["FORMATS", "guess_format", "open_sequence", "register_format", "summarize"]
