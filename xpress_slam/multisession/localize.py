"""Relocalisation: a new session placed in an existing map, the map left as it is.

The new session's keyframes are taken in time order (as a ship would get them). Until the first fix
each one queries the map's keyframes (``place_recognition.method``) and its matches are verified
without a guess (``LoopVerifier``); the first fix is the first keyframe at which ``multi_session.min_loops``
verified loops of the last ``LOCALIZE_WINDOW_KEYFRAMES`` keyframes are mutually consistent (PCM,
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
from .config import inter_session_place_recognition
from .core import (TRANSFORM_TOLERANCE_PER_M, InterSessionCandidate, SessionKeyframes, inter_session_verifier,
                   placement_agreement)

LOCALIZE_WINDOW_KEYFRAMES = 6
"""The first fix needs ``multi_session.min_loops`` mutually consistent loops to the map among
the verified loops of this many consecutive keyframes."""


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
    loc = _Localizer(map_keyframes, session, odometry, config or XpressSlamConfig())
    for q in range(len(session)):
        if loc.fix is None:
            loc.try_first_fix(q)
        else:
            loc.try_reanchor(q)
    loc.drop_unconfirmed()
    if loc.fix is None:
        return LocalizationResult(session.name, Trajectory.empty("map"), None, None, None, loc.candidates)
    t0 = odometry.stamps_ns[0]
    return LocalizationResult(session.name, loc.placed_trajectory(), loc.fix_keyframe, loc.fix_frame,
                              float((odometry.stamps_ns[loc.fix_frame] - t0) * 1e-9), loc.candidates, loc.fixes)


class _Localizer:
    """The state of one relocalisation as the session's keyframes come in (see the module docstring)."""

    def __init__(self, map_keyframes: SessionKeyframes, session: SessionKeyframes, odometry: Trajectory,
                 cfg: XpressSlamConfig):
        self.map, self.session, self.odometry, self.cfg = map_keyframes, session, odometry, cfg
        self.verifier = inter_session_verifier(cfg)
        self.recognizer = make_place_recognizer(cfg.place_recognition.method, inter_session_place_recognition(cfg))
        for k, desc in enumerate(map_keyframes.descriptors):
            self.recognizer.add(k, desc)
        self.odo = odometry.se2()
        self.dist = odometry.path_length_m()
        self.n_map = len(map_keyframes)
        self.poses = np.concatenate([map_keyframes.poses, self.odo])  # the map's keyframes, then the session's frames
        self.d = np.concatenate([np.zeros(self.n_map), self.dist])
        self.candidates: list[InterSessionCandidate] = []
        self.window: list[tuple[int, InterSessionCandidate]] = []  # (map keyframe, accepted loop) before the fix
        self.fix: np.ndarray | None = None  # session odometry frame -> map frame
        self.fix_frame: int | None = None
        self.fix_keyframe: int | None = None
        self.fixes: list[int] = []
        self.pending: InterSessionCandidate | None = None  # the last loop after the fix, awaiting a second one
        self.used: set[int] = set()  # ids of the loops the fixes rest on

    def query(self, q: int, guess_of: np.ndarray | None) -> InterSessionCandidate | None:
        """Keyframe ``q``'s matches in the map, verified in rank order (with the odometry from ``guess_of``
        as the guess when given); the first accepted one, or None."""
        cand, f = self.cfg.backend.candidates, int(self.session.frames[q])
        for rank, m in enumerate(self.recognizer.query(self.session.descriptors[q], k=cand.top_k)):
            if m.score < self.recognizer.threshold(cand.min_score):
                continue
            guess = None if guess_of is None else relative_pose(self.map.poses[m.frame_id], guess_of @ self.odo[f])
            travelled = 0.0 if self.fixes == [] else float(self.dist[f] - self.dist[self.fixes[-1]])
            res = self.verifier.verify(self.map.keyframes[m.frame_id], self.session.keyframes[q], guess, travelled)
            c = InterSessionCandidate(f, int(self.map.frames[m.frame_id]), rank, float(m.score), res, 1, 0, m.frame_id)
            self.candidates.append(c)
            if res.accepted:
                return c
        return None

    def consistent(self, loops: list[tuple[int, InterSessionCandidate]]):
        """PCM over (map keyframe, loop) pairs, the map's keyframe poses taken as exact."""
        return consistent_loops(np.array([m for m, _ in loops]), np.array([c.query_frame for _, c in loops]) + self.n_map,
                                np.array([c.result.relative for _, c in loops]), self.poses, self.d)

    def agreeing(self, loops: list[InterSessionCandidate]) -> list[int]:
        """Of loops PCM kept, the largest set that agree on one placement of the session in the map
        (``multi_session.transform_tolerance_m``, ``placement_agreement``); all when the check is off."""
        ms = self.cfg.multi_session
        if ms.transform_tolerance_m is None or len(loops) < 2:
            return list(range(len(loops)))
        f = np.array([c.query_frame for c in loops])
        place = np.array([self.anchor(c, c.query_frame) for c in loops])
        d = np.abs(self.dist[f][:, None] - self.dist[f][None])
        kept, _ = placement_agreement(place, self.odo[f][:, :2, 2], d, ms.transform_tolerance_m,
                                      TRANSFORM_TOLERANCE_PER_M)
        return kept

    def anchor(self, c: InterSessionCandidate, frame: int) -> np.ndarray:
        """The session odometry -> map transform that loop ``c`` (at session frame ``frame``) gives."""
        return self.map.poses[c.match_keyframe] @ c.result.relative @ se2_inverse(self.odo[frame])

    def try_first_fix(self, q: int) -> None:
        """Before the fix: keyframe ``q``'s loop joins the window; the fix when enough of it agree."""
        ms = self.cfg.multi_session
        c = self.query(q, None)
        if c is None:
            return
        self.window.append((c.match_keyframe, c))
        self.window = [(m, w) for m, w in self.window
                       if q - _kf_of(self.session, w.query_frame) < LOCALIZE_WINDOW_KEYFRAMES]
        if len(self.window) < ms.min_loops:
            return
        res = self.consistent(self.window)
        kept = self.agreeing([self.window[k][1] for k in res.kept])
        kept = [res.kept[k] for k in kept]
        if len(kept) < ms.min_loops:
            return
        self.used.update(id(self.window[k][1]) for k in kept)
        _, last = self.window[kept[-1]]
        self.fix = self.anchor(last, last.query_frame)
        self.fix_frame, self.fix_keyframe = int(self.session.frames[q]), q
        self.fixes.append(last.query_frame)
        log.info("%s: first fix at keyframe %d (frame %d) from %d consistent loops", self.session.name, q,
                 self.fix_frame, len(res.kept))

    def try_reanchor(self, q: int) -> None:
        """After the fix: re-anchor only on two loops that agree (one wrong ICP fit rarely repeats the
        same error)."""
        c = self.query(q, self.fix)
        if c is None:
            return
        if self.pending is not None:
            res = self.consistent([(p.match_keyframe, p) for p in (self.pending, c)])
            if len(res.kept) == 2 and len(self.agreeing([self.pending, c])) == 2:
                f = int(self.session.frames[q])
                self.fix = self.anchor(c, f)
                self.fixes.append(f)
                self.used.update((id(self.pending), id(c)))
        self.pending = c

    def drop_unconfirmed(self) -> None:
        """A verified loop no fix rests on was not trusted (no second loop agreed with it)."""
        for c in self.candidates:
            if c.accepted and id(c) not in self.used:
                c.result.accepted, c.result.gate = False, "unconfirmed"
                c.result.reason = "verified, but no other loop to the map agreed with it"

    def placed_trajectory(self) -> Trajectory:
        """The frames from the first fix on, each placed by the latest fix at or before it."""
        frames = np.arange(self.fix_frame, len(self.odometry))
        placed = np.empty((len(frames), 3, 3))
        current, k = None, 0
        fix_at = {c.query_frame: c for c in self.candidates if c.accepted and c.query_frame in self.fixes}
        anchors = sorted(self.fixes)
        for n, f in enumerate(frames):
            while k < len(anchors) and anchors[k] <= f:
                current = self.anchor(fix_at[anchors[k]], anchors[k])
                k += 1
            placed[n] = current @ self.odo[f]
        return Trajectory.from_matrices(self.odometry.stamps_ns[frames], placed, frame="map")


def _kf_of(session: SessionKeyframes, frame: int) -> int:
    return int(np.searchsorted(session.frames, frame))
