"""Several sessions of the same waters in one pose graph.

Each session first runs alone (``SlamPipeline``: odometry, intra-session loops, its own pose graph).
Then every keyframe of a later session queries the keyframes of each earlier session through the
same chain as a loop within a session: place-recognition candidate -> yaw hypotheses -> translation
search -> ICP -> gates (``LoopVerifier``, without an odometry guess: the two sessions' frames are
unrelated) -> set consistency (PCM, ``backend.consistency``) over the verified loops of each pair of
sessions, the cycles closed through the two sessions' loop-closed trajectories. A pair of sessions is
joined only by at least ``min_loops`` mutually consistent loops. The first session fixes the frame;
sessions reached from it through joined pairs are anchored and go with it into one pose graph
(odometry chains, intra- and inter-session loops, robust kernel); any other session stays in its own
frame and is reported as unanchored, never placed by guess.

Pure: no files, no plots (``io.multisession_results`` writes the run folder).
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..backend.consistency import ConsistencyResult, consistent_loops, max_clique
from ..backend.loop_closure import MatchCandidate
from ..backend.pose_graph import OptimizationResult, PoseGraph
from ..backend.verification import POLAR_N_AZIMUTH, POLAR_N_RANGE, KeyframeData, LoopVerifier, VerificationResult
from ..config import XpressSlamConfig
from ..errors import FrameReadError, XpressSlamError
from ..evaluation.loops import is_wrong, loop_pose_errors
from ..evaluation.trajectory import gps_reference, position_errors, umeyama_se2
from ..geometry import relative_pose, se2_inverse
from ..pipeline import RunPoses, SlamResult
from ..place_recognition import XpressDescriptor, make_place_recognizer
from ..radar.polar import frame_polar
from ..types import Sequence, Trajectory
from .config import inter_session_place_recognition

CONSISTENCY_DISTANCE_SCALE = 0.25
"""Set consistency closes each pair of inter-session loops through the two sessions' loop-closed
trajectories, which drift less than the odometry: their error between two loops is taken as the
odometry's (``backend.consistency``) over this share of the distance between them."""
TRANSFORM_TOLERANCE_PER_M = 0.01
"""Two inter-session loops agree on a session's placement within ``multi_session.transform_tolerance_m``
plus this share of the path between them (the trajectories' drift)."""


log = logging.getLogger(__name__)


@dataclass
class SessionKeyframes:
    """What inter-session matching (and relocalisation) needs of a session's keyframes."""

    name: str
    frames: np.ndarray
    """(K,) frame index of each keyframe in its session."""
    stamps_ns: np.ndarray
    poses: np.ndarray
    """(K, 3, 3) keyframe poses in the session's frame (loop-closed)."""
    keyframes: list[KeyframeData]
    """Local map and polar image per keyframe (``frame_id`` = position in this list)."""
    descriptors: list[Any]
    """Place-recognition descriptor per keyframe."""
    true_poses: np.ndarray | None = None
    """(K, 3, 3) true poses in the world frame (simulator), for judging loops; None without."""

    def __len__(self) -> int:
        return len(self.frames)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Plain arrays (for an NPZ): poses, stamps, descriptors (XPRESS: histogram + cluster count), the
        polar images and the local maps (concatenated, with per-keyframe offsets)."""
        pts = [kf.points for kf in self.keyframes]
        offsets = np.concatenate([[0], np.cumsum([len(p) for p in pts])]).astype(np.int64)
        out = {"frames": np.asarray(self.frames, np.int64), "stamps_ns": np.asarray(self.stamps_ns, np.int64),
               "poses": np.asarray(self.poses, float).reshape(-1, 3, 3),
               "polars": np.array([kf.polar for kf in self.keyframes], np.uint8),
               "resolution_m": np.array([kf.resolution_m for kf in self.keyframes], float),
               "points": np.concatenate(pts).astype(np.float32) if pts else np.zeros((0, 2), np.float32),
               "point_offsets": offsets}
        if self.descriptors and not isinstance(self.descriptors[0], XpressDescriptor):
            raise XpressSlamError("only XPRESS descriptors can be stored for relocalisation")
        out["descriptor_histograms"] = np.array([d.histogram for d in self.descriptors], np.float32)
        out["descriptor_cluster_counts"] = np.array([d.cluster_count for d in self.descriptors], np.int64)
        if self.true_poses is not None:
            out["true_poses"] = np.asarray(self.true_poses, float).reshape(-1, 3, 3)
        return out

    @classmethod
    def from_arrays(cls, name: str, a: dict[str, np.ndarray]) -> "SessionKeyframes":
        off = a["point_offsets"]
        kfs = [KeyframeData(k, np.asarray(a["points"][off[k]:off[k + 1]], float), a["polars"][k],
                            float(a["resolution_m"][k])) for k in range(len(a["frames"]))]
        desc = [XpressDescriptor(h, int(c), np.zeros((0, 5)))
                for h, c in zip(a["descriptor_histograms"], a["descriptor_cluster_counts"])]
        return cls(name, a["frames"], a["stamps_ns"], a["poses"], kfs, desc, a.get("true_poses"))


def session_keyframes(result: SlamResult, sequence: Sequence, config: XpressSlamConfig,
                      progress: Callable[[int], None] | None = None) -> SessionKeyframes:
    """The keyframes of a finished single-session run: their local maps from the run, their poses from
    its loop-closed trajectory, descriptor and polar image from the frames read again."""
    recognizer = make_place_recognizer(config.place_recognition.method, config.place_recognition)
    poses = result.optimized.se2()
    frames, descs, kfs = [], [], []
    for f in sorted(result.keyframe_points):
        try:
            frame = sequence[f]
        except FrameReadError as exc:
            log.warning("%s; keyframe left out of inter-session matching", exc)
            continue
        polar, _ = frame_polar(frame, POLAR_N_AZIMUTH, POLAR_N_RANGE)
        kfs.append(KeyframeData(len(frames), np.asarray(result.keyframe_points[f], float), polar, frame.resolution_m))
        descs.append(recognizer.describe(frame))
        frames.append(f)
        if progress is not None:
            progress(1)
    idx = np.asarray(frames, np.int64)
    truth = result.ground_truth.se2()[idx] if result.ground_truth is not None else None
    return SessionKeyframes(result.sequence_name, idx, result.optimized.stamps_ns[idx], poses[idx], kfs, descs, truth)


@dataclass
class InterSessionCandidate(MatchCandidate):
    """One place-recognition match of a keyframe of ``query_session`` in ``match_session`` and its
    verification. Frames are frame indices within each session."""

    query_session: int
    match_session: int
    match_keyframe: int = -1
    """Position of the match among the other session's keyframes."""

    def to_row(self, names: list[str] | None = None) -> dict[str, Any]:
        """A flat record for the inter-session loops.csv (sessions by name when ``names`` is given)."""
        name = (lambda k: names[k]) if names is not None else (lambda k: k)
        return {"query_session": name(self.query_session), "match_session": name(self.match_session),
                **super().to_row()}


def match_sessions(query: SessionKeyframes, database: SessionKeyframes, query_index: int, match_index: int,
                   config: XpressSlamConfig, verifier: LoopVerifier | None = None,
                   progress: Callable[[int], None] | None = None) -> list[InterSessionCandidate]:
    """Every keyframe of ``query`` against the keyframes of ``database``: the ``backend.candidates.top_k``
    matches verified best first, up to the first accepted one (``LoopVerifier`` without an odometry guess)."""
    cand = config.backend.candidates
    verifier = verifier or inter_session_verifier(config)
    recognizer = make_place_recognizer(config.place_recognition.method, inter_session_place_recognition(config))
    for k, d in enumerate(database.descriptors):
        recognizer.add(k, d)
    out = []
    min_score = recognizer.threshold(cand.min_score)
    for q, desc in enumerate(query.descriptors):
        for rank, m in enumerate(recognizer.query(desc, k=cand.top_k)):
            if m.score < min_score:
                res = VerificationResult(False, f"descriptor score {m.score:.3f} < {min_score:.3f}",
                                         gate="descriptor")
            else:
                res = verifier.verify(database.keyframes[m.frame_id], query.keyframes[q])
            out.append(InterSessionCandidate(int(query.frames[q]), int(database.frames[m.frame_id]), rank,
                                             float(m.score), res, query_index, match_index, m.frame_id))
            if res.accepted:
                break
        if progress is not None:
            progress(1)
    return out


def consistent_pair(candidates: list[InterSessionCandidate], query: SlamResult, match: SlamResult,
                    config: XpressSlamConfig) -> ConsistencyResult | None:
    """PCM over the accepted loops between two sessions; those outside the largest consistent set are
    marked rejected ('inconsistent'). The cycles are closed through both sessions' loop-closed
    trajectories (concatenated: the match session's frames first), whose drift between two loops is
    taken as the odometry's over ``CONSISTENCY_DISTANCE_SCALE`` times the distance."""
    acc = [c for c in candidates if c.accepted]
    if not acc:
        return None
    pm, pq = match.optimized.se2(), query.optimized.se2()
    poses = np.concatenate([pm, pq])
    scale = CONSISTENCY_DISTANCE_SCALE
    dist = scale * np.concatenate([match.optimized.path_length_m(), query.optimized.path_length_m()])
    res = consistent_loops(np.array([c.match_frame for c in acc]), np.array([c.query_frame for c in acc]) + len(pm),
                           np.array([c.result.relative for c in acc]), poses, dist)
    kept = set(res.kept)
    for k, c in enumerate(acc):
        if k not in kept:
            c.result.accepted, c.result.gate = False, "inconsistent"
            c.result.reason = (f"inconsistent: agrees with {res.agreement(k)} of the {len(kept)} inter-session "
                               f"loops of the largest consistent set")
    return res


def placement_agreement(place: np.ndarray, x: np.ndarray, distance_m: np.ndarray, tolerance_m: float,
                        tolerance_per_m: float) -> tuple[list[int], np.ndarray]:
    """The largest set of loops that agree on one placement of a session: ``place`` (n, 3, 3) each loop's
    transform of the session's frame into the other's, ``x`` (n, 2) each loop's keyframe in the session's
    frame, ``distance_m`` (n, n) the path between two loops. Loops a and b agree when the two
    placements put each one's keyframe within ``tolerance_m + tolerance_per_m * distance`` of each
    other. Returns (kept indices, (n, n) the larger of the two misplacements in metres)."""
    n = len(place)
    mapped = np.einsum("aij,bj->abi", place[:, :2, :2], x) + place[:, None, :2, 2]  # [a, b]: b's keyframe by a
    own = mapped[np.arange(n), np.arange(n)]
    e = np.linalg.norm(mapped - own[None], axis=2)
    e = np.maximum(e, e.T)
    return max_clique(e <= tolerance_m + tolerance_per_m * distance_m), e


def agreeing_pair(candidates: list[InterSessionCandidate], query: SlamResult, match: SlamResult,
                  config: XpressSlamConfig) -> list[int] | None:
    """The accepted loops between two sessions that agree on one placement of the query session in the
    match session's frame (``multi_session.transform_tolerance_m``); the others are marked rejected
    ('transform'). Returns the indices (among the accepted loops) kept, None when the check is off."""
    ms = config.multi_session
    acc = [c for c in candidates if c.accepted]
    if ms.transform_tolerance_m is None or len(acc) < 2:
        return None if ms.transform_tolerance_m is None else list(range(len(acc)))
    pm, pq = match.optimized.se2(), query.optimized.se2()
    dm, dq = match.optimized.path_length_m(), query.optimized.path_length_m()
    qf = np.array([c.query_frame for c in acc])
    mf = np.array([c.match_frame for c in acc])
    place = pm[mf] @ np.array([c.result.relative for c in acc]) @ se2_inverse(pq[qf])  # query frame -> match frame
    d = np.maximum(np.abs(dq[qf][:, None] - dq[qf][None]), np.abs(dm[mf][:, None] - dm[mf][None]))
    kept, e = placement_agreement(place, pq[qf][:, :2, 2], d, ms.transform_tolerance_m, TRANSFORM_TOLERANCE_PER_M)
    keep = set(kept)
    for k, c in enumerate(acc):
        if k not in keep:
            worst = float(np.median(e[k, kept])) if kept else float("nan")
            c.result.accepted, c.result.gate = False, "transform"
            c.result.reason = (f"transform: places the session {worst:.1f} m (median) from where the "
                               f"{len(kept)} agreeing inter-session loops put it")
    return kept


@dataclass
class MultiSessionResult:
    """Every session of a multi-session run, placed in the first session's frame where anchored."""

    sessions: list[SlamResult]
    """The single-session runs (their own frames, their own metrics)."""
    keyframes: list[SessionKeyframes]
    candidates: list[InterSessionCandidate]
    anchored: list[bool]
    """Per session: placed in the common frame (the first session is, always)."""
    trajectories: list[Trajectory]
    """Per session: its loop-closed trajectory in the common frame ('map'), or in its own frame
    ('odom:<name>') when unanchored."""
    graph: PoseGraph
    optimization: OptimizationResult
    node_offsets: list[int | None]
    """Per session: index of its first frame in the joint graph (None: not in it)."""
    reference: list[Trajectory | None] = field(default_factory=list)
    """Per session: GPS in the first session's local ENU at its frame stamps (None without GPS)."""
    alignment_se2: np.ndarray | None = None
    """3x3: the common frame into local ENU, fitted on the first session alone."""
    ate_rmse_m: list[float | None] = field(default_factory=list)
    """Per session: ATE RMSE in ENU after ``alignment_se2`` (None: unanchored or no GPS)."""
    ate_odometry_in_map_m: list[float | None] = field(default_factory=list)
    """Per session: the same of its odometry started at its first pose in the map (``odometry_in_frame``)."""
    errors_in_map_m: list[dict[str, tuple[np.ndarray, np.ndarray]] | None] = field(default_factory=list)
    """Per session: {'odometry', 'loop-closed'}: (GPS distance travelled, position error) at its frames with
    GPS, in ENU after ``alignment_se2`` (None: unanchored or no GPS)."""
    geodetic_origin: tuple[float, float] | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def names(self) -> list[str]:
        return [s.sequence_name for s in self.sessions]

    @property
    def accepted(self) -> list[InterSessionCandidate]:
        return [c for c in self.candidates if c.accepted]

    @property
    def n_wrong(self) -> int | None:
        if any(c.wrong is None for c in self.accepted):
            return None
        return sum(bool(c.wrong) for c in self.accepted)

    def in_enu(self, traj: Trajectory) -> Trajectory:
        """A trajectory in the common frame carried into local ENU by ``alignment_se2`` (the first session's)."""
        e = traj.transformed(self.alignment_se2)
        e.frame = "enu"
        return e

    def enu_trajectories(self) -> list[Trajectory | None]:
        """Per session: its common-frame trajectory in local ENU (None: unanchored or no alignment)."""
        if self.alignment_se2 is None:
            return [None] * len(self.sessions)
        return [self.in_enu(t) if a else None for t, a in zip(self.trajectories, self.anchored)]

    def odometry_in_frame(self, k: int) -> Trajectory:
        """Session ``k``'s odometry-only trajectory in the frame of its loop-closed one: in the map started at
        the session's first pose there (as a run alone starts both at one pose); unanchored, its own."""
        s, t = self.sessions[k], self.trajectories[k]
        if not self.anchored[k]:
            odo = s.odometry.subset(slice(None))
        else:
            odo = s.odometry.transformed(t.se2()[0] @ se2_inverse(s.odometry.se2()[0]))
        odo.frame = t.frame
        return odo

    def run_poses(self, k: int) -> RunPoses:
        """Session ``k`` as its sub-folder is written: in the common frame ('map') and, when the first session
        has GPS, in its local ENU by the first session's alignment alone; an unanchored session in its own
        frame ('odom:<name>'), not tied to the map's ENU."""
        t, odo = self.trajectories[k], self.odometry_in_frame(k)
        if not self.anchored[k]:
            return RunPoses(odo, t, "own frame, not placed in the map")
        if self.alignment_se2 is None:
            return RunPoses(odo, t, "the map's frame: no GPS on the first session")
        ref = self.reference[k] if self.reference else None
        errors = self.errors_in_map_m[k] if self.errors_in_map_m else None
        ate = {"odometry": self.ate_odometry_in_map_m[k], "loop-closed": self.ate_rmse_m[k]} if errors else {}
        return RunPoses(odo, t, "the first session's alignment", self.in_enu(odo), self.in_enu(t), ref,
                        ref.transformed(se2_inverse(self.alignment_se2)) if ref is not None else None,
                        errors or {}, ate, self.geodetic_origin)

    def session_rows(self) -> list[dict[str, Any]]:
        """One row per session (tables and metrics.json)."""
        rows = []
        for k, s in enumerate(self.sessions):
            acc = [c for c in self.accepted if k in (c.query_session, c.match_session)]
            m = s.metrics_optimized
            rows.append({"session": s.sequence_name, "frames": s.n_frames, "keyframes": len(self.keyframes[k]),
                         "anchored": bool(self.anchored[k]), "frame": self.trajectories[k].frame,
                         "inter_session_loops": len(acc), "intra_session_loops": len(s.loops),
                         "ate_alone_m": m.ate_rmse_m if m is not None else None,
                         "ate_in_map_m": self.ate_rmse_m[k] if self.ate_rmse_m else None,
                         "ate_odometry_in_map_m": self.ate_odometry_in_map_m[k] if self.ate_odometry_in_map_m
                         else None})
        return rows

    def summary(self) -> dict[str, Any]:
        """The JSON-ready content of metrics.json."""
        return {"sessions": self.session_rows(),
                "inter_session": {"candidates": len(self.candidates), "accepted": len(self.accepted),
                                  "wrong": self.n_wrong, "by_gate": _gate_counts(self.candidates)},
                "alignment": "first session alone (Umeyama SE(2) to its GPS)",
                "unanchored": [n for n, a in zip(self.names, self.anchored) if not a],
                "per_session": [s.summary() for s in self.sessions],
                "optimization": {"n_nodes": self.graph.n_poses, "n_loop_factors": self.graph.n_loops,
                                 "initial_error": self.optimization.initial_error,
                                 "final_error": self.optimization.final_error},
                "notes": list(self.notes)}


def judge(c: InterSessionCandidate, true_match: np.ndarray, true_query: np.ndarray, config: XpressSlamConfig) -> None:
    """Ground truth: the verified relative pose's error against the true one (3x3 true poses of the two
    keyframes in one world frame); ``wrong`` when accepted beyond ``evaluation.loops``' thresholds."""
    if c.result.relative is None:
        return
    err_m, err_deg = loop_pose_errors(c.result.relative[None], true_match[None], true_query[None])
    c.true_error_m, c.true_error_deg = float(err_m[0]), float(err_deg[0])
    c.wrong = bool(c.accepted and is_wrong(err_m, err_deg)[0])


def _gate_counts(cands: list[InterSessionCandidate]) -> dict[str, int]:
    out: dict[str, int] = {}
    for c in cands:
        key = "verified" if c.accepted else (c.result.gate or "other")
        out[key] = out.get(key, 0) + 1
    return out


def _anchor(n: int, links: dict[tuple[int, int], list[InterSessionCandidate]],
            sessions: list[SlamResult]) -> list[np.ndarray | None]:
    """Per session: the 3x3 from its own frame into the first session's (breadth first over the joined
    pairs; each step from the pair's first kept loop), None when not reachable."""
    frames: list[np.ndarray | None] = [None] * n
    frames[0] = np.eye(3)
    todo = deque([0])
    while todo:
        a = todo.popleft()
        for (q, m), loops in links.items():
            for known, other in ((m, q), (q, m)):
                if known != a or frames[other] is not None:
                    continue
                c = loops[0]
                tm = sessions[m].optimized.se2()[c.match_frame]
                tq = sessions[q].optimized.se2()[c.query_frame]
                q_in_m = tm @ c.result.relative @ se2_inverse(tq)  # query session's frame into the match's
                frames[other] = frames[a] @ (q_in_m if other == q else se2_inverse(q_in_m))
                todo.append(other)
    return frames


def inter_session_verifier(config: XpressSlamConfig) -> LoopVerifier:
    """The loop verifier with the inter-session overlap gate (``multi_session.min_inlier_ratio``)."""
    v = config.backend.verification
    ratio = config.multi_session.min_inlier_ratio
    return LoopVerifier(v if ratio is None else v.model_copy(update={"min_inlier_ratio": ratio}))


class MultiSessionMapper:
    """Joins finished single-session runs into one map (see the module docstring)."""

    def __init__(self, config: XpressSlamConfig | None = None):
        self.config = config or XpressSlamConfig()

    def run(self, sessions: list[SlamResult], keyframes: list[SessionKeyframes], sequences: list[Sequence],
            progress: Callable[[int], None] | None = None) -> MultiSessionResult:
        """``progress(1)`` after each keyframe query against one other session."""
        cfg = self.config
        n = len(sessions)
        if n < 2:
            raise XpressSlamError("a multi-session map needs at least two sessions")
        verifier = inter_session_verifier(cfg)
        candidates: list[InterSessionCandidate] = []
        links: dict[tuple[int, int], list[InterSessionCandidate]] = {}
        for q in range(1, n):
            for m in range(q):
                pair = match_sessions(keyframes[q], keyframes[m], q, m, cfg, verifier, progress)
                consistent_pair(pair, sessions[q], sessions[m], cfg)
                agreeing_pair(pair, sessions[q], sessions[m], cfg)
                candidates += pair
                kept = [c for c in pair if c.accepted]
                if len(kept) >= cfg.multi_session.min_loops:
                    links[(q, m)] = kept
                    log.info("%s -> %s: %d of %d candidates accepted as inter-session loops",
                             sessions[q].sequence_name, sessions[m].sequence_name, len(kept), len(pair))
                else:  # too few to trust: none goes into the graph
                    for c in kept:
                        c.result.accepted, c.result.gate = False, "too few"
                        c.result.reason = (f"too few consistent loops between the two sessions: {len(kept)} < "
                                           f"multi_session.min_loops = {cfg.multi_session.min_loops}")
                    log.info("%s -> %s: 0 of %d candidates accepted (%d verified and consistent, fewer than "
                             "multi_session.min_loops = %d)", sessions[q].sequence_name, sessions[m].sequence_name,
                             len(pair), len(kept), cfg.multi_session.min_loops)
        self._judge(candidates, sessions)
        to_common = _anchor(n, links, sessions)
        anchored = [t is not None for t in to_common]
        graph, offsets = self._graph(sessions, to_common, candidates)
        optimization = graph.optimize()
        trajs = []
        for k, s in enumerate(sessions):
            if offsets[k] is None:
                t = s.optimized.subset(slice(None))
                t.frame = f"odom:{s.sequence_name}"
            else:
                t = Trajectory.from_matrices(s.optimized.stamps_ns,
                                             optimization.poses[offsets[k]:offsets[k] + s.n_frames], frame="map")
            trajs.append(t)
        out = MultiSessionResult(sessions, keyframes, candidates, anchored, trajs, graph, optimization, offsets)
        for k, a in enumerate(anchored):
            if not a:
                out.notes.append(f"{sessions[k].sequence_name}: unanchored (no {cfg.multi_session.min_loops} "
                                 f"consistent inter-session loops to an anchored session); kept in its own frame")
        self._evaluate(out, sequences)
        return out

    def _judge(self, candidates: list[InterSessionCandidate], sessions: list[SlamResult]) -> None:
        """Ground truth (simulator): each verified loop's pose error against the true relative pose."""
        truths = [s.ground_truth for s in sessions]
        for c in candidates:
            tq, tm = truths[c.query_session], truths[c.match_session]
            if tq is not None and tm is not None:
                judge(c, tm.se2()[c.match_frame], tq.se2()[c.query_frame], self.config)

    def _graph(self, sessions: list[SlamResult], to_common: list[np.ndarray | None],
               candidates: list[InterSessionCandidate]) -> tuple[PoseGraph, list[int | None]]:
        """One pose graph of the anchored sessions: odometry chains, intra-session loops, inter-session loops."""
        graph = PoseGraph(self.config.backend.pose_graph)
        offsets: list[int | None] = [None] * len(sessions)
        for k, s in enumerate(sessions):
            if to_common[k] is None:
                continue
            offsets[k] = base = graph.n_poses
            odo, init = s.odometry.se2(), to_common[k] @ s.optimized.se2()
            for f in range(s.n_frames):
                graph.add_pose(init[f])
                if f:
                    graph.add_odometry(base + f - 1, base + f, relative_pose(odo[f - 1], odo[f]))
            for lp in s.loops:
                graph.add_loop(base + lp.i, base + lp.j, lp.relative, covariance=lp.covariance)
        for c in candidates:
            oq, om = offsets[c.query_session], offsets[c.match_session]
            if c.accepted and oq is not None and om is not None:
                graph.add_loop(om + c.match_frame, oq + c.query_frame, c.result.relative,
                               covariance=c.result.covariance)
        return graph, offsets

    def _evaluate(self, out: MultiSessionResult, sequences: list[Sequence]) -> None:
        """GPS of every session in the first session's local ENU; the common frame aligned to it by the
        first session alone; each anchored session's ATE after that alignment."""
        cfg = self.config.evaluation
        origin = getattr(sequences[0], "geodetic_origin", None)
        refs: list[Trajectory | None] = []
        for seq, t in zip(sequences, out.trajectories):
            gps = getattr(seq, "gps", None)
            try:
                refs.append(gps_reference(gps, origin, t.stamps_ns, cfg) if gps is not None and len(gps) >= 2 else None)
            except XpressSlamError as exc:
                out.notes.append(f"{seq.name}: no GPS reference ({exc})")
                refs.append(None)
        out.reference, out.geodetic_origin = refs, origin
        out.ate_rmse_m = [None] * len(refs)
        out.ate_odometry_in_map_m = [None] * len(refs)
        out.errors_in_map_m = [None] * len(refs)
        if refs[0] is None:
            out.notes.append("first session without GPS: sessions not evaluated in the map")
            return
        first = out.trajectories[0]
        sel = np.isin(first.stamps_ns, refs[0].stamps_ns)
        out.alignment_se2 = umeyama_se2(first.xy[sel], refs[0].xy)
        for k, (t, ref) in enumerate(zip(out.trajectories, refs)):
            if ref is None or not out.anchored[k]:
                continue
            sel = np.isin(t.stamps_ns, ref.stamps_ns)
            err = {name: (ref.path_length_m(), position_errors(out.in_enu(est), ref)[sel])
                   for name, est in (("odometry", out.odometry_in_frame(k)), ("loop-closed", t))}
            out.errors_in_map_m[k] = err
            out.ate_odometry_in_map_m[k], out.ate_rmse_m[k] = (float(np.sqrt(np.nanmean(err[n][1] ** 2)))
                                                               for n in ("odometry", "loop-closed"))
