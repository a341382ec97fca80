"""The loop-closure stage: keyframes -> place-recognition candidates -> verification -> loop constraints.

A chain of plain steps (as in KISS-SLAM): every ``keyframes.every_frames`` frames (or metres), the
keyframe's local map (its points and those of the few frames before it, laid on its own by ICP, in its
vessel frame) and a coarse polar image are kept; its descriptor queries the place-recognition database
for frames older than the recent window; each of the ``top_k`` matches is verified (``verification``), and a
verified one becomes a ``LoopConstraint``. Before the final optimisation the verified loops go
through the set-consistency step (``consistency``: the largest set of loops that can all be true
together through the odometry) and those kept go into the pose graph. Every candidate is recorded
with its scores, decision, the gate that decided it and the reason. Pure: no files, no plots.
"""

from __future__ import annotations

import logging
import multiprocessing
import signal
import threading
import time
from collections import deque
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import KW_ONLY, dataclass
from typing import Any

import numpy as np

from ..geometry import pose_distance, relative_pose, se2_inverse, se2_params, transform_points
from ..place_recognition import make_place_recognizer
from ..place_recognition.base import PlaceRecognizer
from ..place_recognition.config import PlaceRecognitionConfig
from ..radar.points import voxel_subsample
from ..radar.polar import frame_polar
from ..types import RadarFrame
from .config import BackendConfig, VerificationConfig
from .consistency import LOOP_COVARIANCE as CONSISTENCY_LOOP_COVARIANCE
from .consistency import ConsistencyResult, consistent_loops
from .verification import (POLAR_N_AZIMUTH, POLAR_N_RANGE, VOXEL_SIZE_PX, KeyframeData, LoopVerifier, VerificationResult,
                           align_onto, persistent_points)

KEYFRAME_EVERY_M = 0.0
"""A frame is also a keyframe after this much odometry travel since the last one (0 = off: keyframes come
every ``backend.keyframes.every_frames`` frames, as the paper's queries)."""
LOCAL_MAP_FRAMES = 3
"""Frames (the keyframe and those before it) in a keyframe's local map."""
LOCAL_MAP_ALIGN_PX = 3.0
"""Correspondence distance (radar pixels) of the ICP laying the local map's frames on the keyframe (0 = their
odometry poses). The odometry's frame-to-frame poses are good to a few tenths of a degree, which smears land
2 km away by metres; on turns seen while the ship moves that was enough to shift loops 10-30 m."""
LOCAL_MAP_VIEW_PX = 3.0
"""A local-map point is seen in another of its frames when one of that frame's points is this close (radar
pixels), plus ``verification.local_map_view_deg`` of arc at its range."""
LOCAL_MAP_MAX_POINTS = 4000
"""Local maps are subsampled to at most this many points (the verification's cost)."""
CONFIRM_GAP_FRAMES = 0
"""Temporal confirmation, off (0): with n > 0 a verified loop is added only when the verified loop of a keyframe
at most n frames later agrees with it through the odometry. The set consistency (``backend.consistency``),
which judges every loop against all the others, does that job."""
CONFIRM_TOLERANCE_PX = 5.0
"""Agreement of that confirmation (radar pixels): translation + yaw x ``CONSISTENCY_LEVER_M``."""

CONSISTENCY_LEVER_M = 500.0
"""Two consecutive loops are compared by translation plus yaw times this lever (m)."""

log = logging.getLogger(__name__)


@dataclass
class MatchCandidate:
    """A match of a query frame to an earlier frame and what verification made of it: the fields every
    loop candidate has (within a session, ``LoopCandidate``; between sessions,
    ``multisession.core.InterSessionCandidate``)."""

    query_frame: int
    match_frame: int
    rank: int
    """0 = the best match of this query."""
    descriptor_score: float
    result: VerificationResult
    _: KW_ONLY
    true_error_m: float = float("nan")
    """Ground truth: translation error of the verified relative pose against the true one (m)."""
    true_error_deg: float = float("nan")
    """Ground truth: yaw error of the verified relative pose against the true one (deg)."""
    wrong: bool | None = None
    """Ground truth: accepted with a relative pose beyond the evaluation's thresholds (None: not known)."""

    @property
    def accepted(self) -> bool:
        return self.result.accepted

    def to_row(self) -> dict[str, Any]:
        """A flat record of the match, its verification and its ground-truth judgement (for a CSV)."""
        r = self.result
        rel = se2_params(r.relative) if r.relative is not None else np.full(3, np.nan)
        return {
            "query_frame": self.query_frame, "match_frame": self.match_frame,
            "rank": self.rank, "descriptor_score": self.descriptor_score,
            "decision": r.decision,
            "gate": r.gate, "reason": r.reason, "hypothesis": r.hypothesis, "inlier_ratio": r.inlier_ratio,
            "rmse_m": r.rmse_m,
            "yaw_guess_deg": float(np.rad2deg(r.yaw_guess_rad)), "yaw_peak_ratio": r.yaw_peak_ratio,
            "constraint_ratio": r.constraint_ratio,
            "rel_x_m": float(rel[0]), "rel_y_m": float(rel[1]), "rel_yaw_deg": float(np.rad2deg(rel[2])),
            "correction_m": r.correction_m, "correction_deg": r.correction_deg,
            "allowed_correction_m": r.allowed_correction_m, "sigma_m": r.sigma_m,
            "sigma_yaw_deg": float(np.rad2deg(np.sqrt(r.covariance[2, 2]))) if r.covariance is not None else np.nan,
            "n_query_points": r.n_query_points, "n_match_points": r.n_candidate_points,
            "true_error_m": self.true_error_m, "true_error_deg": self.true_error_deg,
            "wrong": "" if self.wrong is None else int(self.wrong),
        }


@dataclass
class LoopCandidate(MatchCandidate):
    """One place-recognition match of a keyframe within a session and what verification made of it."""

    query_stamp_ns: int
    match_stamp_ns: int
    travelled_m: float
    """Odometry distance travelled between the two frames."""
    verify_ms: float = 0.0
    source: str = "place recognition"
    """Who proposed it: 'place recognition' (a descriptor match) or 'odometry' (the nearest earlier
    keyframe by the odometry's estimate; its descriptor score is NaN)."""
    true_distance_m: float = float("nan")
    """Ground-truth distance of the two frames, when the sequence has ground truth (evaluation only)."""

    def to_row(self) -> dict[str, Any]:
        """A flat record for loops.csv."""
        return {**super().to_row(), "query_stamp_ns": self.query_stamp_ns, "match_stamp_ns": self.match_stamp_ns,
                "source": self.source, "travelled_m": self.travelled_m, "verify_ms": self.verify_ms,
                "true_distance_m": self.true_distance_m}


@dataclass(frozen=True)
class LoopConstraint:
    """A verified loop: the pose of frame ``j`` (query) seen from frame ``i`` (the earlier match)."""

    i: int
    j: int
    relative: np.ndarray
    """3x3 SE(2), inv(T_i) @ T_j."""
    candidate: int
    """Index of its ``LoopCandidate`` in ``LoopClosure.candidates``."""
    covariance: np.ndarray | None = None
    """3x3 covariance of ``relative`` (its registration's, ``VerificationResult.covariance``)."""


@dataclass
class LoopClosureTimings:
    descriptor_s: float = 0.0
    retrieval_s: float = 0.0
    verification_s: float = 0.0
    local_map_s: float = 0.0


@dataclass
class _Recent:
    index: int
    pose: np.ndarray
    points: np.ndarray


@dataclass(frozen=True)
class _Match:
    """A candidate to verify: what a verification worker needs of it."""

    rank: int
    frame_id: int
    score: float
    keyframe: KeyframeData
    odom_rel: np.ndarray
    travelled_m: float
    source: str = "place recognition"


@dataclass
class _Pending:
    """A keyframe whose candidates are being verified (``done`` holds their results once known)."""

    index: int
    stamp_ns: int
    query: KeyframeData
    matches: list[_Match]
    future: Future | None = None
    done: list[tuple[_Match, VerificationResult, float]] | None = None


_WORKER_VERIFIERS: dict[str, LoopVerifier] = {}


def _verify_matches(config: VerificationConfig, query: KeyframeData, matches: list[_Match], min_score: float,
                    verifier: LoopVerifier | None = None) -> list[tuple[_Match, VerificationResult, float]]:
    """Verify a keyframe's matches best first, up to the first accepted one: (match, result, seconds).

    Runs in the main process (``verifier`` given) or in a verification worker, which keeps one
    verifier per config.
    """
    if verifier is None:
        key = config.model_dump_json()
        verifier = _WORKER_VERIFIERS.get(key)
        if verifier is None:
            verifier = _WORKER_VERIFIERS[key] = LoopVerifier(config)
    out = []
    for m in matches:
        tv = time.perf_counter()
        if m.score < min_score:
            res = VerificationResult(False, f"descriptor score {m.score:.3f} < {min_score:.3f}", gate="descriptor")
        else:
            res = verifier.verify(m.keyframe, query, m.odom_rel, m.travelled_m)
        out.append((m, res, time.perf_counter() - tv))
        if res.accepted:
            break  # one verified loop per keyframe is enough for the graph
    return out


class _WorkerPool(ProcessPoolExecutor):
    """A process pool whose workers never see Ctrl-C: they start with SIGINT blocked (a mask survives
    the spawn), so the main process handles it alone, stops after its current frame and still
    collects their results (a worker hit while importing would print a traceback and die)."""

    def submit(self, *args, **kwargs):
        if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
            return super().submit(*args, **kwargs)
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            return super().submit(*args, **kwargs)  # spawns the workers (and the pool's thread) on first use
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)


class LoopClosure:
    """Stateful loop-closure stage; feed it every frame in order with ``process``."""

    def __init__(self, config: BackendConfig | None = None, pr_config: PlaceRecognitionConfig | None = None,
                 recognizer: PlaceRecognizer | None = None):
        self.config = config or BackendConfig()
        self.pr_config = pr_config or PlaceRecognitionConfig()
        self.recognizer = recognizer or make_place_recognizer(self.pr_config.method, self.pr_config)
        self.min_score = self.recognizer.threshold(self.config.candidates.min_score)
        """Matches of the place recognizer scoring below this are rejected without verification."""
        self.verifier = LoopVerifier(self.config.verification)
        self.keyframes: dict[int, KeyframeData] = {}
        self.candidates: list[LoopCandidate] = []
        self.timings = LoopClosureTimings()
        self._recent: deque[_Recent] = deque(maxlen=LOCAL_MAP_FRAMES)
        self._poses: dict[int, np.ndarray] = {}
        self._distance: dict[int, float] = {}
        self._stamps: dict[int, int] = {}
        self._last_kf: int | None = None
        self._pending: LoopConstraint | None = None
        self._verified: list[LoopConstraint] = []
        """Verified loops held for the set-consistency step at ``finish``."""
        self.consistency: ConsistencyResult | None = None
        self._last_kf_distance = 0.0
        self._inflight: deque[_Pending] = deque()
        self._executor: ProcessPoolExecutor | None = None
        self._workers = self.config.verification_workers

    @property
    def n_keyframes(self) -> int:
        return len(self.keyframes)

    def is_keyframe(self, index: int, distance_m: float) -> bool:
        k = self.config.keyframes
        if self._last_kf is None:
            return True
        if index - self._last_kf >= k.every_frames:
            return True
        return KEYFRAME_EVERY_M > 0 and distance_m - self._last_kf_distance >= KEYFRAME_EVERY_M

    def _nearest_keyframe(self, pose: np.ndarray, max_id: int, exclude: set[int]) -> int | None:
        """The keyframe (id <= max_id, not in ``exclude``) nearest to ``pose`` by the odometry, if within
        ``candidates.odometry_radius_m``."""
        radius = self.config.candidates.odometry_radius_m
        ids = [k for k in self.keyframes if k <= max_id and k not in exclude]
        if radius <= 0 or not ids:
            return None
        xy = np.array([self._poses[k][:2, 2] for k in ids])
        d = np.hypot(*(xy - pose[:2, 2]).T)
        best = int(np.argmin(d))
        return ids[best] if d[best] <= radius else None

    def _local_map(self, pose: np.ndarray, resolution_m: float) -> np.ndarray:
        """The recent frames' points in the vessel frame of ``pose`` (the last of them, the keyframe), the
        earlier ones laid on the keyframe's points by ICP from their odometry poses
        (``LOCAL_MAP_ALIGN_PX``); with ``local_map_min_views`` only the points that persist from
        frame to frame; voxel-subsampled and capped."""
        c = self.config.verification
        inv = se2_inverse(pose)
        recent = [r for r in self._recent if len(r.points)]
        if not recent:
            return np.zeros((0, 2), np.float32)
        earlier = [r for r in recent if r is not self._recent[-1]]
        laid = align_onto(self._recent[-1].points, [r.points for r in earlier], [inv @ r.pose for r in earlier],
                          LOCAL_MAP_ALIGN_PX * resolution_m)
        rel = dict(zip((r.index for r in earlier), laid))
        parts = [transform_points(rel.get(r.index, inv @ r.pose), r.points) for r in recent]
        if c.local_map_min_views > 1:
            masks = persistent_points(parts, LOCAL_MAP_VIEW_PX * resolution_m, c.local_map_min_views,
                                      np.deg2rad(c.local_map_view_deg))
            parts = [p[m] for p, m in zip(parts, masks)]
        pts = voxel_subsample(np.concatenate(parts), 0.5 * VOXEL_SIZE_PX * resolution_m)
        if len(pts) > LOCAL_MAP_MAX_POINTS:
            pts = pts[np.linspace(0, len(pts) - 1, LOCAL_MAP_MAX_POINTS).astype(np.int64)]
        return pts.astype(np.float32)

    def process(self, index: int, frame: RadarFrame | None, pose: np.ndarray, points: np.ndarray,
                distance_m: float) -> list[LoopConstraint]:
        """One frame: ``pose`` its odometry pose (3x3), ``points`` (N, 2) vessel frame, ``distance_m``
        the odometry distance travelled so far. ``frame=None`` (an unreadable frame) only keeps count.

        Returns the loop constraints confirmed by now: with ``verification_workers`` the candidates of a
        keyframe are verified in a worker process and their loops come out at a later call, always in
        keyframe order; ``finish()`` at the end returns the rest.
        """
        pose = np.asarray(pose, float)
        self._poses[index] = pose
        self._distance[index] = float(distance_m)
        if frame is None:
            return []
        self._stamps[index] = int(frame.stamp_ns)
        self._recent.append(_Recent(index, pose, np.asarray(points, float).reshape(-1, 2)))
        if not self.is_keyframe(index, distance_m):
            return []
        self._last_kf, self._last_kf_distance = index, float(distance_m)
        c = self.config

        t0 = time.perf_counter()
        descriptor = self.recognizer.describe(frame)
        t1 = time.perf_counter()
        max_id = index - c.candidates.recent_window_frames
        matches = self.recognizer.query(descriptor, k=c.candidates.top_k, max_id=max_id) if max_id >= 0 else []
        self.recognizer.add(index, descriptor)
        t2 = time.perf_counter()
        polar, _ = frame_polar(frame, POLAR_N_AZIMUTH, POLAR_N_RANGE)
        kf = KeyframeData(index, self._local_map(pose, frame.resolution_m), polar, frame.resolution_m)
        self.keyframes[index] = kf
        t3 = time.perf_counter()
        self.timings.descriptor_s += t1 - t0
        self.timings.retrieval_s += t2 - t1
        self.timings.local_map_s += t3 - t2

        todo = []
        for rank, m in enumerate(matches):
            cand_kf = self.keyframes.get(m.frame_id)
            if cand_kf is None:  # not one of ours (a database filled by someone else)
                continue
            todo.append(_Match(rank, m.frame_id, float(m.score), cand_kf,
                               relative_pose(self._poses[m.frame_id], pose),
                               float(distance_m - self._distance[m.frame_id])))
        near = self._nearest_keyframe(pose, max_id, {m.frame_id for m in todo})
        if near is not None:  # verified last: only when place recognition's matches all fail
            todo.append(_Match(len(todo), near, float("nan"), self.keyframes[near],
                               relative_pose(self._poses[near], pose), float(distance_m - self._distance[near]),
                               source="odometry"))
        job = _Pending(index, int(frame.stamp_ns), kf, todo)
        if todo and self._workers > 0:
            job.future = self._pool().submit(_verify_matches, c.verification, kf, todo, self.min_score)
        else:
            job.done = self._verify_here(job)
        self._inflight.append(job)
        return self._collect(block=False)

    def finish(self) -> list[LoopConstraint]:
        """Wait for the verifications still running, then run the set-consistency step over every
        verified loop; returns the loop constraints not yet returned (call once, at the end)."""
        try:
            out = self._collect(block=True)
            return out + self._consistent_set()
        finally:
            if self._executor is not None:
                self._executor.shutdown(wait=True)
                self._executor = None

    def close(self) -> None:
        """Stop the verification worker without waiting for its results (after an error)."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = None
        self._inflight.clear()

    def _pool(self) -> ProcessPoolExecutor:
        if self._executor is None:
            # spawn: a forked child could inherit a lock held by the frame-reading thread
            self._executor = _WorkerPool(self.config.verification_workers,
                                         mp_context=multiprocessing.get_context("spawn"))
        return self._executor

    def _verify_here(self, job: _Pending) -> list[tuple[_Match, VerificationResult, float]]:
        return _verify_matches(self.config.verification, job.query, job.matches, self.min_score, self.verifier)

    def _collect(self, block: bool) -> list[LoopConstraint]:
        """Take the verified keyframes in keyframe order: record their candidates, confirm their loops."""
        out: list[LoopConstraint] = []
        while self._inflight:
            job = self._inflight[0]
            if job.done is None:
                if not block and not job.future.done():
                    break
                try:
                    job.done = job.future.result()
                except BrokenProcessPool as exc:
                    if self._workers > 0:
                        log.warning("the loop-verification worker process failed (%s): verifying in this process "
                                    "from now on. A script must start the pipeline under `if __name__ == "
                                    "'__main__':` for a worker to start; or set backend.verification_workers: 0",
                                    exc)
                        self._workers = 0
                    job.done = self._verify_here(job)
            self._inflight.popleft()
            for m, res, dt in job.done:
                self.timings.verification_s += dt
                cand = LoopCandidate(job.index, m.frame_id, m.rank, m.score, res, job.stamp_ns,
                                     self._stamps[m.frame_id], m.travelled_m, dt * 1e3, source=m.source)
                self.candidates.append(cand)
                log.debug("loop candidate %d -> %d (score %.3f): %s, %s", job.index, m.frame_id, m.score,
                          res.decision, res.reason)
                if res.accepted:
                    out += self._hold(self._confirm(LoopConstraint(m.frame_id, job.index, res.relative,
                                                                   len(self.candidates) - 1, res.covariance)))
        return out

    def _hold(self, loops: list[LoopConstraint]) -> list[LoopConstraint]:
        """With the set-consistency step on, verified loops wait for it; else they go out now."""
        if not self.config.consistency.enabled:
            return loops
        self._verified += loops
        return []

    def _consistent_set(self) -> list[LoopConstraint]:
        """PCM over the held loops: those outside the largest consistent set are rejected."""
        loops, self._verified = self._verified, []
        if not loops:
            return []
        n_frames = max(self._poses) + 1
        poses = np.tile(np.eye(3), (n_frames, 1, 1))
        dist = np.zeros(n_frames)
        for k, p in self._poses.items():
            poses[k], dist[k] = p, self._distance[k]
        covs = None
        if CONSISTENCY_LOOP_COVARIANCE == "registration" and all(lp.covariance is not None
                                                                            for lp in loops):
            covs = np.array([lp.covariance for lp in loops])
        res = consistent_loops([lp.i for lp in loops], [lp.j for lp in loops], np.array([lp.relative for lp in loops]),
                               poses, dist, covs)
        self.consistency = res
        kept = set(res.kept)
        for k, lp in enumerate(loops):
            r = self.candidates[lp.candidate].result
            if k in kept:
                r.reason = f"{r.reason}; consistent with {res.agreement(k)} of {len(kept) - 1} other loops"
            else:
                r.accepted, r.gate = False, "inconsistent"
                r.reason = (f"inconsistent: agrees with {res.agreement(k)} of the {len(kept)} loops of the "
                            f"largest consistent set")
        log.info("set consistency: %d of %d verified loops kept", len(kept), len(loops))
        return [lp for k, lp in enumerate(loops) if k in kept]

    def _confirm(self, loop: LoopConstraint) -> list[LoopConstraint]:
        """Temporal consistency: a verified loop goes into the graph only once the loop of a nearby
        keyframe agrees with it through the odometry (one wrong ICP fit rarely repeats the same error)."""
        if CONFIRM_GAP_FRAMES == 0:
            return [loop]
        cand = self.candidates[loop.candidate]
        cand.result.accepted, cand.result.gate = False, "unconfirmed"
        cand.result.reason = "verified, awaiting a consistent loop"
        prev, self._pending = self._pending, loop
        if prev is None or loop.j - prev.j > CONFIRM_GAP_FRAMES:
            return []
        # where prev's loop puts this query, seen from this loop's match, via the odometry
        predicted = (relative_pose(self._poses[loop.i], self._poses[prev.i]) @ prev.relative
                     @ relative_pose(self._poses[prev.j], self._poses[loop.j]))
        px_m = self.keyframes[loop.j].resolution_m
        tol_m = CONFIRM_TOLERANCE_PX * px_m
        disagreement = pose_distance(predicted, loop.relative, CONSISTENCY_LEVER_M)
        if disagreement > tol_m:
            prev_cand = self.candidates[prev.candidate]
            if not prev_cand.accepted:
                prev_cand.result.reason = (f"verified, but the loop of frame {loop.j} disagrees by "
                                           f"{disagreement:.0f} m")
            return []
        out = []
        for lp in (prev, loop):
            cc = self.candidates[lp.candidate]
            if not cc.accepted:
                cc.result.accepted, cc.result.gate = True, "verified"
                cc.result.reason = f"verified, consistent within {disagreement:.0f} m"
                out.append(lp)
        return out
