"""Evaluation of loop closures by their relative pose against ground truth. Pure maths.

A loop says "keyframe ``j`` is at ``relative`` seen from keyframe ``i``". It is **wrong** when that
relative pose is more than ``WRONG_LOOP_ERROR_M`` (translation) or ``WRONG_LOOP_ERROR_DEG`` (yaw) off
the true ``inv(T_i) @ T_j``, each checked on its own - never by how far apart the two passes are (a
pass 800 m away that is aligned right is a good loop; a pass 10 m away aligned 30 m off is not).

**Loop recall**: of the keyframes that truly have an earlier keyframe within ``recall_radius_m``
outside the recent window (places the back-end could have closed a loop at), the share that got at
least one correct accepted loop.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import relative_pose, se2_params, wrap_angle
from .config import LoopEvaluationConfig

WRONG_LOOP_ERROR_M = 10.0
"""A loop whose relative pose is this far off the truth in translation is wrong: a few radar pixels, well above
ICP's error on a right loop and well below what a loop to another place is off ..."""
WRONG_LOOP_ERROR_DEG = 2.0
"""... or more than this off in yaw (checked on its own)."""


def loop_pose_errors(relatives: np.ndarray, true_i: np.ndarray, true_j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(translation error m, |yaw error| deg) of (N, 3, 3) loop poses inv(T_i) @ T_j against the
    true poses of their two frames ((N, 3, 3) each)."""
    rel = np.asarray(relatives, float).reshape(-1, 3, 3)
    truth = relative_pose(np.asarray(true_i, float).reshape(-1, 3, 3), np.asarray(true_j, float).reshape(-1, 3, 3))
    e = se2_params(relative_pose(truth, rel)).reshape(-1, 3)
    return np.hypot(e[:, 0], e[:, 1]), np.rad2deg(np.abs(wrap_angle(e[:, 2])))


def is_wrong(error_m: np.ndarray, error_deg: np.ndarray) -> np.ndarray:
    """Per loop: its pose is off by more than the translation or the yaw threshold."""
    return (np.asarray(error_m) > WRONG_LOOP_ERROR_M) | (np.asarray(error_deg) > WRONG_LOOP_ERROR_DEG)


def revisit_keyframes(keyframes: np.ndarray, true_xy: np.ndarray, radius_m: float, recent_window_frames: int
                      ) -> np.ndarray:
    """The keyframes (frame indices, sorted) that truly have an earlier keyframe within ``radius_m``
    and at least ``recent_window_frames`` frames before them. ``true_xy``: (N, 2) per frame."""
    kf = np.unique(np.asarray(keyframes, np.int64))
    if len(kf) < 2:
        return kf[:0]
    xy = np.asarray(true_xy, float)[kf]
    tree = cKDTree(xy)
    out = []
    for a, frame in enumerate(kf):
        near = tree.query_ball_point(xy[a], radius_m)
        if any(kf[b] <= frame - recent_window_frames for b in near):
            out.append(int(frame))
    return np.array(out, np.int64)


@dataclass
class LoopEvaluation:
    """The loop numbers of one run against ground truth (``to_dict()`` is JSON-ready)."""

    n_candidates: int
    n_accepted: int
    n_wrong: int
    error_m_median: float
    error_m_max: float
    error_deg_median: float
    error_deg_max: float
    true_distance_m_median: float
    true_distance_m_max: float
    n_revisit_keyframes: int
    """Keyframes with an earlier keyframe truly within the recall radius (outside the recent window)."""
    n_recalled: int
    """Of those, the ones with at least one correct accepted loop."""
    config: LoopEvaluationConfig = field(default_factory=LoopEvaluationConfig)

    @property
    def recall(self) -> float:
        return self.n_recalled / self.n_revisit_keyframes if self.n_revisit_keyframes else float("nan")

    def to_dict(self) -> dict[str, Any]:
        def num(v: float) -> float | None:
            return float(v) if np.isfinite(v) else None

        return {"n_candidates": self.n_candidates, "n_accepted": self.n_accepted, "n_wrong": self.n_wrong,
                "wrong_loop_error_m": WRONG_LOOP_ERROR_M, "wrong_loop_error_deg": WRONG_LOOP_ERROR_DEG,
                "error_m_median": num(self.error_m_median), "error_m_max": num(self.error_m_max),
                "error_deg_median": num(self.error_deg_median), "error_deg_max": num(self.error_deg_max),
                "true_distance_m_median": num(self.true_distance_m_median),
                "true_distance_m_max": num(self.true_distance_m_max),
                "recall_radius_m": self.config.recall_radius_m, "n_revisit_keyframes": self.n_revisit_keyframes,
                "n_recalled": self.n_recalled, "recall": num(self.recall)}


def evaluate_loops(query: np.ndarray, match: np.ndarray, relatives: np.ndarray, accepted: np.ndarray,
                   true_poses: np.ndarray, keyframes: np.ndarray, recent_window_frames: int,
                   cfg: LoopEvaluationConfig | None = None) -> tuple[LoopEvaluation, np.ndarray, np.ndarray]:
    """Evaluate loop candidates (frame indices ``query``, ``match``; (N, 3, 3) ``relatives`` =
    inv(T_match) @ T_query, NaN where verification gave none; boolean ``accepted``) against the true
    poses (F, 3, 3) of every frame.

    Returns the ``LoopEvaluation`` and, per candidate, its translation (m) and yaw (deg) errors (NaN
    without a relative pose).
    """
    cfg = cfg or LoopEvaluationConfig()
    q, m = np.asarray(query, np.int64), np.asarray(match, np.int64)
    rel = np.asarray(relatives, float).reshape(-1, 3, 3)
    acc = np.asarray(accepted, bool)
    truth = np.asarray(true_poses, float)
    err_m, err_deg = np.full(len(q), np.nan), np.full(len(q), np.nan)
    ok = np.isfinite(rel).all(axis=(1, 2))
    if ok.any():
        err_m[ok], err_deg[ok] = loop_pose_errors(rel[ok], truth[m[ok]], truth[q[ok]])
    wrong = acc & is_wrong(np.nan_to_num(err_m, nan=np.inf), np.nan_to_num(err_deg, nan=np.inf))
    correct = acc & ~wrong
    dist = np.hypot(*(truth[q, :2, 2] - truth[m, :2, 2]).T) if len(q) else np.zeros(0)
    revisits = revisit_keyframes(keyframes, truth[:, :2, 2], cfg.recall_radius_m, recent_window_frames)
    recalled = np.intersect1d(revisits, q[correct])

    def stat(v: np.ndarray, f) -> float:
        return float(f(v)) if len(v) else float("nan")

    ev = LoopEvaluation(
        n_candidates=len(q), n_accepted=int(acc.sum()), n_wrong=int(wrong.sum()),
        error_m_median=stat(err_m[acc], np.median), error_m_max=stat(err_m[acc], np.max),
        error_deg_median=stat(err_deg[acc], np.median), error_deg_max=stat(err_deg[acc], np.max),
        true_distance_m_median=stat(dist[acc], np.median), true_distance_m_max=stat(dist[acc], np.max),
        n_revisit_keyframes=len(revisits), n_recalled=len(recalled), config=cfg)
    return ev, err_m, err_deg
