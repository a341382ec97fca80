"""Scan-to-map radar odometry (KISS-ICP on radar points, seeded by a polar yaw prior)."""

from .config import OdometryConfig
from .pipeline import OdometryPipeline, OdometryResult, check_usable_frames, run_odometry
from .radar_odometry import OdometryStep, RadarOdometry

__all__ = ["OdometryConfig", "OdometryPipeline", "OdometryResult", "OdometryStep", "RadarOdometry",
           "check_usable_frames", "run_odometry"]
