"""Config of: trajectory evaluation against GPS, loops against ground truth, the place-recognition protocol."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..config_base import Section


class LoopEvaluationConfig(Section):
    """Loop closures against ground truth: a loop is judged by its relative pose, never by how far apart
    the two passes are (``evaluation.loops.WRONG_LOOP_ERROR_M`` / ``WRONG_LOOP_ERROR_DEG``)."""

    recall_radius_m: float = Field(500.0, gt=0, description="Loop recall: keyframes with an earlier one truly "
                                   "this close need a correct loop.")
    """The earlier keyframe must lie outside the recent window (``backend.candidates.recent_window_frames``)."""


class PrEvaluationConfig(Section):
    """The paper's place-recognition protocol (IV-B/C), used by ``pr-eval``; its query stride is
    ``place_recognition.experiment.QUERY_STRIDE``."""

    revisit_radius_m: float = Field(100.0, gt=0.0, description="A match is true when the two GPS positions are "
                                    "this close (ablation: 10/50/200).")
    exclude_recent_frames: int = Field(50, ge=0, description="Intra-session: database frames newer than query - n "
                                       "are not considered.")


class EvaluationConfig(Section):
    """Trajectory evaluation against GPS: alignment, segment lengths of the drift (GPS association:
    ``evaluation.trajectory.MAX_GPS_GAP_S``)."""

    alignment: Literal["umeyama", "first"] = Field(
        "umeyama", description="Headline ATE alignment: 'umeyama' (SE(2) least squares) or 'first' (first pose).")
    """'umeyama' is SE(2) least squares without scale, as evo's align. Both alignments are always computed
    and reported by name; this chooses the headline."""
    segment_lengths_m: list[float] = Field(
        [200.0, 400.0, 800.0, 1600.0], min_length=1, description="Travelled-distance segments of the KITTI-style "
        "relative error.")
    """Ship routes: 0.2-1.6 km; a ship makes ~15 m per antenna turn, and metre-level GPS noise dominates
    shorter segments."""
    loops: LoopEvaluationConfig = Field(default_factory=LoopEvaluationConfig,
                                        description="Loop closures against ground truth (SLAM runs).")
    place_recognition: PrEvaluationConfig = Field(default_factory=PrEvaluationConfig,
                                                  description="The place-recognition protocol (pr-eval).")
