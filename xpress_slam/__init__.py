"""xpress_slam: radar-only SLAM for ships with X-band marine radar.

Stages, each usable alone: ``xpress_slam.radar`` (polar images, point extraction),
``xpress_slam.odometry`` (KISS-ICP scan-to-scan odometry), ``xpress_slam.place_recognition``
(XPRESS and baselines), ``xpress_slam.backend`` (loop verification, pose graph),
``xpress_slam.evaluation`` (trajectory and place-recognition metrics), ``xpress_slam.datasets``
(readers), ``xpress_slam.simulation`` (the X-band radar simulator).
"""

from .config import XpressSlamConfig, load_config
from .datasets import guess_format, open_sequence
from .errors import DataError, XpressSlamError
from .types import GpsTrack, RadarFrame, RadarSettings, Sequence, Trajectory

__version__ = "0.1.0"

__all__ = [
    "DataError", "GpsTrack", "RadarFrame", "RadarSettings", "Sequence", "Trajectory", "XpressSlamConfig",
    "XpressSlamError", "guess_format", "load_config", "open_sequence", "__version__",
]
