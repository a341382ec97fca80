"""xpress_slam: radar-only SLAM for ships with X-band marine radar.

Stages, each usable alone: ``xpress_slam.radar`` (polar images, point extraction),
``xpress_slam.odometry`` (KISS-ICP scan-to-map odometry), ``xpress_slam.place_recognition``
(XPRESS and baselines), ``xpress_slam.backend`` (loop verification, pose graph),
``xpress_slam.evaluation`` (trajectory and place-recognition metrics), ``xpress_slam.datasets``
(readers), ``xpress_slam.simulation`` (the X-band radar simulator). ``xpress_slam.runs`` holds every
command as a function (``runs.slam``, ``runs.batch``, ...) that writes its run folder and returns its
results.
"""

from .config import XpressSlamConfig, load_config
from .datasets import guess_format, open_sequence
from .errors import DataError, XpressSlamError
from .types import GpsTrack, RadarFrame, RadarSettings, Sequence, Trajectory

__version__ = "0.1.0"

# The pipeline and every stage, imported on first use (``xpress_slam.SlamPipeline``) so that
# ``import xpress_slam`` stays light and free of import cycles.
_LAZY = {
    "SlamPipeline": "pipeline", "SlamResult": "pipeline", "run_slam": "pipeline",
    "RadarOdometry": "odometry", "OdometryPipeline": "odometry", "run_odometry": "odometry",
    "extract_points": "radar.points",
    "make_place_recognizer": "place_recognition",
    "LoopClosure": "backend.loop_closure", "LoopVerifier": "backend.verification",
    "PoseGraph": "backend.pose_graph",
    "evaluate_trajectory": "evaluation.trajectory",
    "simulate": "simulation", "simulate_to_folder": "simulation",
    "write_slam_run": "io.slam_results",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'xpress_slam' has no attribute {name!r}")


__all__ = [
    "DataError", "GpsTrack", "RadarFrame", "RadarSettings", "Sequence", "Trajectory", "XpressSlamConfig",
    "XpressSlamError", "guess_format", "load_config", "open_sequence", "__version__", *_LAZY,
]
