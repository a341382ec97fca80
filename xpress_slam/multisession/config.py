"""Config of multi-session SLAM and relocalisation (inter-session loops between sessions' keyframes)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from pydantic import Field

from ..config_base import Section
from ..place_recognition.config import PlaceRecognitionConfig

if TYPE_CHECKING:
    from ..config import XpressSlamConfig


class MultiSessionConfig(Section):
    """How sessions are joined: every keyframe of a later session queries the keyframes of each earlier
    one (``place_recognition.method``; its ``backend.candidates.top_k`` matches, scoring at least
    ``backend.candidates.min_score``), which go through the loop verification
    (``backend.verification``, without an odometry guess: the sessions' frames are unrelated) and the
    set-consistency step (``backend.consistency``) per pair of sessions."""

    shifted_queries: bool = Field(True, description="Inter-session XPRESS queries also from shifted centres "
                                  "(xpress.query_shifts).")
    """Two sessions' passes lie tens of metres apart, which changes V_ESS (docs/multi_session.md); also
    what ``pr-eval --db`` queries with."""
    min_inlier_ratio: float | None = Field(0.35, ge=0.0, le=1.0, description="Overlap gate between sessions; "
                                           "None = backend.verification's.")
    """Also the coarse-overlap gate. Other days see other vessels, clutter and rain, so two sessions'
    local maps share less than two laps of one session do; 0.35 was chosen on held-out sessions
    (docs/multi_session.md), the set-consistency step and ``min_loops`` guarding it."""
    min_loops: int = Field(2, ge=1, description="Consistent loops needed to place a session in another (or in "
                           "a map).")
    """A wrong inter-session loop is worse than none."""
    transform_tolerance_m: float | None = Field(8.0, gt=0.0, description="Two loops must place a session alike "
                                                "within this (m), plus a share of the path.")
    """Each inter-session loop places the query session in the match session's frame (the loop's pose
    through both loop-closed trajectories). Two loops agree when the two placements put each loop's
    keyframe within this of each other, plus ``multisession.core.TRANSFORM_TOLERANCE_PER_M`` of the path between them
    (the trajectories' drift); the largest set of loops that all agree is kept, the rest rejected
    ('transform'), before the session is placed. None = off (PCM alone). Chosen on held-out
    sessions (docs/multi_session.md)."""


def inter_session_place_recognition(config: "XpressSlamConfig") -> PlaceRecognitionConfig:
    """The place-recognition config of inter-session queries: ``place_recognition`` with XPRESS's
    ``query_shifts`` on when ``multi_session.shifted_queries`` (multi-session runs, localize, pr-eval --db)."""
    pr = config.place_recognition
    if not config.multi_session.shifted_queries or pr.xpress.query_shifts:
        return pr
    return pr.model_copy(update={"xpress": pr.xpress.model_copy(update={"query_shifts": True})})
