"""Evaluation against references: trajectories against GPS (``trajectory``)."""

from .config import EvaluationConfig
from .trajectory import (TrajectoryMetrics, evaluate_against_ground_truth, evaluate_against_reference,
                         evaluate_trajectory, gps_reference)

__all__ = ["EvaluationConfig", "TrajectoryMetrics", "evaluate_against_ground_truth", "evaluate_against_reference",
           "evaluate_trajectory",
           "gps_reference"]
