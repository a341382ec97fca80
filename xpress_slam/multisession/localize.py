"""Relocalisation: a new session placed in an existing map, the map left as it is.

The new session's keyframes are taken in time order (as a ship would get them). Until the first fix
each one queries the map's keyframes (``place_recognition.method``) and its matches are verified
without a guess (``LoopVerifier``); the first fix is the first keyframe at which ``localize_min_loops``
verified loops of the last ``localize_window_keyframes`` keyframes are mutually consistent (PCM,
``backend.consistency``; the map's keyframe poses taken as exact). From then on every frame is placed
by the odometry from the last fix, and every later keyframe's matches are verified with that
prediction as the odometry guess: a loop within the verifier's allowed correction for the distance
travelled since the last fix re-anchors the session once the next such loop agrees with it (PCM on the
pair; a verified loop no other loop agrees with is 'unconfirmed'). The map is never re-optimised.

Pure: no files, no plots.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..backend.consistency import consistent_loops
from ..config import XpressSlamConfig
from ..geometry import relative_pose, se2_inverse
from ..place_recognition import make_place_recognizer
from ..types import Trajectory
from .core import InterSessionCandidate, SessionKeyframes, inter_session_verifier

log = logging.getLogger(__name__)


@dataclass
class LocalizationResult:
    """Where a session was placed in a map, frame by frame from its first fix on."""

    name: str
    trajectory: Trajectory
    """Map-frame poses of the frames from the first fix on ('map'); empty without a fix."""
    first_fix_keyframe: int | None
    """How many keyframes of the session had come before the first fix (None: no fix)."""
    first_fix_frame: int | None
    first_fix_s: float | None
    """Seconds from the session's first frame to the first fix."""
    candidates: list[InterSessionCandidate]
    fixes: list[int] = field(default_factory=list)
    """Frame indices at which the session was (re-)anchored."""
    errors_m: np.ndarray | None = None
    """Per frame of ``trajectory``: position error against GPS in the map's ENU (NaN: no fix / no GPS)."""
    map_errors_m: np.ndarray | None = None
    """Per frame of ``trajectory``: position error relative to the map (ground truth; see ``errors_to_map``)."""

    def summary(self) -> dict[str, Any]:
        e = self.errors_m[np.isfinite(self.errors_m)] if self.errors_m is not None else np.zeros(0)
        return {"session": self.name, "first_fix_keyframe": self.first_fix_keyframe,
                "first_fix_frame": self.first_fix_frame, "first_fix_s": self.first_fix_s,
                "n_fixes": len(self.fixes), "candidates": len(self.candidates),
                "accepted": sum(c.accepted for c in self.candidates),
                "wrong": (None if any(c.wrong is None for c in self.candidates if c.accepted)
                          else sum(bool(c.wrong) for c in self.candidates if c.accepted)),
                "error_rmse_m": float(np.sqrt(np.mean(e ** 2))) if len(e) else None,
                "error_median_m": float(np.median(e)) if len(e) else None,
                "error_max_m": float(np.max(e)) if len(e) else None,
                **_stats("map_error", self.map_errors_m)}


def _stats(prefix: str, errors: np.ndarray | None) -> dict[str, float | None]:
    e = errors[np.isfinite(errors)] if errors is not None else np.zeros(0)
    return {f"{prefix}_rmse_m": float(np.sqrt(np.mean(e ** 2))) if len(e) else None,
            f"{prefix}_median_m": float(np.median(e)) if len(e) else None,
            f"{prefix}_max_m": float(np.max(e)) if len(e) else None}


def errors_to_map(trajectory: Trajectory, truth: Trajectory, map_keyframes: SessionKeyframes) -> np.ndarray:
    """Per frame: how far the session is placed from where the map puts that place (ground truth).

    For each frame, the map keyframe truly nearest to it; the error is the translation between the
    frame's pose seen from that keyframe's map pose and the true one (truth seen from the keyframe's
    true pose). It judges the relocalisation alone: a map that is bent against GPS over kilometres
    (its own drift) does not count, only where the session is put relative to the map around it.
    """
    from scipy.spatial import cKDTree

    if map_keyframes.true_poses is None or not len(trajectory):
        return np.full(len(trajectory), np.nan)
    g = truth.interpolate(trajectory.stamps_ns).se2()
    _, k = cKDTree(map_keyframes.true_poses[:, :2, 2]).query(g[:, :2, 2])
    est = relative_pose(map_keyframes.poses[k], trajectory.se2())
    true = relative_pose(map_keyframes.true_poses[k], g)
    return np.hypot(*(est[:, :2, 2] - true[:, :2, 2]).T)


def localize(map_keyframes: SessionKeyframes, session: SessionKeyframes, odometry: Trajectory,
             config: XpressSlamConfig | None = None) -> LocalizationResult:
    """Place ``session`` (its keyframes, with ``poses`` from its odometry) in the map whose keyframes
    (poses in the map frame) are ``map_keyframes``; ``odometry`` has every frame of the session."""
    cfg = config or XpressSlamConfig()
    ms = cfg.multi_session
    verifier = inter_session_verifier(cfg)
    recognizer = make_place_recognizer(cfg.place_recognition.method, cfg.place_recognition)
    for k, desc in enumerate(map_keyframes.descriptors):
        recognizer.add(k, desc)
    odo = odometry.se2()
    dist = odometry.path_length_m()
    n_map = len(map_keyframes)
    cands: list[InterSessionCandidate] = []
    window: list[tuple[int, InterSessionCandidate]] = []  # (map keyframe, accepted loop) before the fix
    fix: np.ndarray | None = None  # session odometry frame -> map frame
    fix_frame, fix_kf, fixes = None, None, []
    pending: InterSessionCandidate | None = None  # the last loop after the fix, awaiting a second one
    used: set[int] = set()  # ids of the loops the fixes rest on
    poses = np.concatenate([map_keyframes.poses, odo])  # the map's keyframes, then the session's frames
    d = np.concatenate([np.zeros(n_map), dist])

    def query(q: int, guess_of: np.ndarray | None) -> InterSessionCandidate | None:
        f = int(session.frames[q])
        for rank, m in enumerate(recognizer.query(session.descriptors[q], k=ms.top_k)):
            if m.score < recognizer.threshold(ms.min_score):
                continue
            guess = None if guess_of is None else relative_pose(map_keyframes.poses[m.frame_id], guess_of @ odo[f])
            travelled = 0.0 if fixes == [] else float(dist[f] - dist[fixes[-1]])
            res = verifier.verify(map_keyframes.keyframes[m.frame_id], session.keyframes[q], guess, travelled)
            c = InterSessionCandidate(f, int(map_keyframes.frames[m.frame_id]), rank, float(m.score), res, 1, 0,
                                      m.frame_id)
            cands.append(c)
            if res.accepted:
                return c
        return None

    for q in range(len(session)):
        f = int(session.frames[q])
        if fix is None:
            c = query(q, None)
            if c is None:
                continue
            window.append((c.match_keyframe, c))
            window = [(m, w) for m, w in window if q - _kf_of(session, w.query_frame) < ms.localize_window_keyframes]
            if len(window) < ms.localize_min_loops:
                continue
            res = consistent_loops(np.array([m for m, _ in window]), np.array([w.query_frame for _, w in window]) + n_map,
                                   np.array([w.result.relative for _, w in window]), poses, d, cfg.backend.consistency)
            if len(res.kept) < ms.localize_min_loops:
                continue
            used.update(id(window[k][1]) for k in res.kept)
            last_m, last = window[res.kept[-1]]
            fix = map_keyframes.poses[last_m] @ last.result.relative @ se2_inverse(odo[last.query_frame])
            fix_frame, fix_kf = f, q
            fixes.append(last.query_frame)
            log.info("%s: first fix at keyframe %d (frame %d) from %d consistent loops", session.name, q, f,
                     len(res.kept))
        else:
            c = query(q, fix)
            if c is None:
                continue
            # re-anchor only on two loops that agree (one wrong ICP fit rarely repeats the same error)
            if pending is not None:
                pair = [pending, c]
                res = consistent_loops(np.array([p.match_keyframe for p in pair]),
                                       np.array([p.query_frame for p in pair]) + n_map,
                                       np.array([p.result.relative for p in pair]), poses, d, cfg.backend.consistency)
                if len(res.kept) == 2:
                    fix = map_keyframes.poses[c.match_keyframe] @ c.result.relative @ se2_inverse(odo[f])
                    fixes.append(f)
                    used.update((id(pending), id(c)))
            pending = c
    for c in cands:  # a verified loop no fix rests on was not trusted (no second loop agreed with it)
        if c.accepted and id(c) not in used:
            c.result.accepted, c.result.gate = False, "unconfirmed"
            c.result.reason = "verified, but no other loop to the map agreed with it"
    if fix is None:
        return LocalizationResult(session.name, Trajectory.empty("map"), None, None, None, cands)
    # frames from the first fix on, each placed by the latest fix at or before it
    frames = np.arange(fix_frame, len(odometry))
    placed = np.empty((len(frames), 3, 3))
    current, k = None, 0
    fix_at = {c.query_frame: c for c in cands if c.accepted and c.query_frame in fixes}
    anchors = sorted(fixes)
    for n, f in enumerate(frames):
        while k < len(anchors) and anchors[k] <= f:
            a = anchors[k]
            c = fix_at[a]
            current = map_keyframes.poses[c.match_keyframe] @ c.result.relative @ se2_inverse(odo[a])
            k += 1
        placed[n] = current @ odo[f]
    traj = Trajectory.from_matrices(odometry.stamps_ns[frames], placed, frame="map")
    t0 = odometry.stamps_ns[0]
    return LocalizationResult(session.name, traj, fix_kf, fix_frame, float((odometry.stamps_ns[fix_frame] - t0) * 1e-9),
                              cands, fixes)


def _kf_of(session: SessionKeyframes, frame: int) -> int:
    return int(np.searchsorted(session.frames, frame))
