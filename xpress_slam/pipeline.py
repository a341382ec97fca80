"""The full SLAM pipeline: odometry -> keyframes -> loop candidates -> verification -> pose graph.

``SlamPipeline(config).run(sequence)`` reads as its list of steps and returns a ``SlamResult``: the
odometry-only trajectory, the optimised one, every loop candidate with its decision, the per-stage
timings and both trajectories' metrics against GPS. Writing the run folder is a separate step
(``xpress_slam.io.slam_results.write_slam_run``), so the pipeline itself does no file I/O.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from .backend.loop_closure import LoopCandidate, LoopClosure, LoopConstraint
from .backend.pose_graph import OptimizationResult, PoseGraph
from .checkpoint import JournaledGraph
from .config import XpressSlamConfig
from .datasets.filtered import with_clutter_filter
from .errors import XpressSlamError
from .evaluation.loops import LoopEvaluation, evaluate_loops, is_wrong
from .evaluation.trajectory import TrajectoryMetrics, evaluate_run
from .geometry import relative_pose
from .odometry import OdometryStep
from .odometry.deskew import deskew_image
from .odometry.pipeline import FrameLoopState, frame_boundary, new_state, odometry_steps, restore_state
from .odometry.timed import with_found_timing
from .types import RadarFrame, Sequence, Trajectory

PREFETCH_FRAMES = True
"""A SLAM run reads the next frame in a background thread while the current one is processed (results are
the same either way; the frames are taken in order)."""

log = logging.getLogger(__name__)


@dataclass
class RunPoses:
    """A run's trajectories in the frame its run folder is written in and, when that frame is tied to the
    earth, in local ENU with the GPS in both: what ``io.slam_results`` writes, plots and lays the map by."""

    odometry: Trajectory
    optimized: Trajectory
    """The two in the run's frame (``Trajectory.frame``): 'odom' (a run alone), 'map' (a session placed in a
    multi-session map), 'odom:<name>' (a session not placed)."""
    alignment: str
    """How ``frame`` is tied to local ENU ('umeyama', 'first', ...), or why it is not ('no GPS')."""
    odometry_enu: Trajectory | None = None
    optimized_enu: Trajectory | None = None
    """The two in local ENU (None: the frame is not tied to the earth)."""
    reference: Trajectory | None = None
    """GPS at the radar stamps in local ENU (None without GPS)."""
    reference_in_frame: Trajectory | None = None
    """The same GPS carried into ``frame``."""
    errors_m: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    """Per estimate ('odometry', 'loop-closed'): (distance travelled, position error) against the GPS, m."""
    ate_m: dict[str, float] = field(default_factory=dict)
    """Per estimate: ATE RMSE against the GPS in ENU (m)."""
    geodetic_origin: tuple[float, float] | None = None
    """(lat, lon) of that local ENU frame."""


@dataclass
class SlamResult:
    """Everything one SLAM run produced (data only; see ``io.slam_results`` for the files)."""

    sequence_name: str
    odometry: Trajectory
    """Odometry-only trajectory, one pose per frame stamp (frame 'odom': the first frame's pose)."""
    optimized: Trajectory
    """The pose-graph trajectory in the same frame."""
    candidates: list[LoopCandidate]
    loops: list[LoopConstraint]
    """The accepted loops that went into the graph."""
    graph: PoseGraph
    optimization: OptimizationResult
    timings_s: dict[str, float]
    """Total seconds per stage ('read' = waiting for the next frame, 'odometry', 'descriptor', 'retrieval', 'verification',
    'graph', 'optimization', 'evaluation') and 'total' (everything but the evaluation)."""
    n_keyframes: int
    n_skipped: int
    n_degenerate: int
    metrics_odometry: TrajectoryMetrics | None = None
    metrics_optimized: TrajectoryMetrics | None = None
    gps: Trajectory | None = None
    """The GPS reference at the frame stamps (local ENU), when the sequence has GPS."""
    ground_truth: Trajectory | None = None
    """True poses at the frame stamps (simulator), for the loop evaluation."""
    loop_evaluation: LoopEvaluation | None = None
    """Loops judged by their relative pose against ground truth (None without it)."""
    keyframes: list[int] = field(default_factory=list)
    """Frame indices of the keyframes."""
    notes: list[str] = field(default_factory=list)
    # --- for the map files (io.map_files): what the loop-closure stage kept of each keyframe
    keyframe_points: dict[int, np.ndarray] = field(default_factory=dict)
    """Per keyframe index: its registered points (its own and the few frames before it), (N, 2) metres in
    its vessel frame; placed by ``optimized`` they form the radar map."""
    map_resolution_m: float = 0.0
    """Metres per radar pixel of the keyframes (the map's cell size)."""
    geodetic_origin: tuple[float, float] | None = None
    """(lat, lon) of the local ENU frame the metrics and the ENU files are in (None without GPS)."""
    interrupted: bool = False
    """The run was stopped before its last frame; the trajectories end at the last frame processed."""
    checkpoint: bytes | None = None
    """The pipeline's state after the last frame of an interrupted run (``SlamPipeline.run(resume=...)``);
    None when the run was complete or stopped inside a frame."""
    resumed_from_frame: int | None = None
    bridged: list[tuple[int, int, str]] = field(default_factory=list)
    """(frame index, stamp ns, reason) of every turn whose pose is the odometry's prediction across it
    ('missing': unreadable; the other reasons from ``odometry.turn_judge``)."""
    source: dict[str, Any] | None = None
    """Where the frames came from ({'path', 'format'}), set by the caller for metrics.json and ``--resume``."""
    timing: dict[str, Any] | None = None
    """The radar's timing the run used, each item stated or found (``odometry.timed.timing_record``)."""

    @property
    def n_frames(self) -> int:
        return len(self.odometry)

    @property
    def frames_per_second(self) -> float:
        t = self.timings_s.get("total", 0.0)
        return self.n_frames / t if t > 0 else float("nan")

    @property
    def accepted(self) -> list[LoopCandidate]:
        return [c for c in self.candidates if c.accepted]

    @property
    def n_wrong_loops(self) -> int | None:
        """Accepted loops whose relative pose is off the truth by more than the evaluation's thresholds
        (``evaluation.loops``: translation or yaw; a wrong geometry, whatever the distance; None without
        ground truth)."""
        return None if self.loop_evaluation is None else self.loop_evaluation.n_wrong

    @property
    def loop_recall(self) -> float | None:
        """Share of the keyframes with a true earlier revisit that got a correct loop (None without
        ground truth)."""
        return None if self.loop_evaluation is None else self.loop_evaluation.recall

    @property
    def ate_reduction_pct(self) -> float | None:
        if self.metrics_odometry is None or self.metrics_optimized is None:
            return None
        before, after = self.metrics_odometry.ate_rmse_m, self.metrics_optimized.ate_rmse_m
        return float(100.0 * (before - after) / before) if before > 0 else None

    def summary(self) -> dict[str, Any]:
        """The JSON-ready content of metrics.json."""
        out: dict[str, Any] = {
            "sequence": self.sequence_name, "n_frames": self.n_frames, "n_keyframes": self.n_keyframes,
            "n_skipped": self.n_skipped, "n_degenerate": self.n_degenerate,
            "bridged_turns": [{"frame": i, "stamp_ns": t, "reason": r} for i, t, r in self.bridged if r != "missing"],
            "n_loop_candidates": len(self.candidates), "n_loops_accepted": len(self.accepted),
            "n_loops_in_graph": len(self.loops), "n_wrong_loops": self.n_wrong_loops,
            "loops_by_gate": self.gate_counts(),
            "loop_evaluation": self.loop_evaluation.to_dict() if self.loop_evaluation else None,
            "ate_reduction_pct": self.ate_reduction_pct,
            "frames_per_second": self.frames_per_second,
            "timings_s": dict(self.timings_s),
            "optimization": {"iterations": self.optimization.iterations, "time_s": self.optimization.time_s,
                             "initial_error": self.optimization.initial_error,
                             "final_error": self.optimization.final_error,
                             "n_nodes": self.graph.n_poses, "n_loop_factors": self.graph.n_loops},
            "odometry": self.metrics_odometry.to_dict() if self.metrics_odometry else None,
            "optimized": self.metrics_optimized.to_dict() if self.metrics_optimized else None,
            "notes": list(self.notes),
            "interrupted": self.interrupted, "resumable": self.checkpoint is not None,
            "resumed_from_frame": self.resumed_from_frame, "source": self.source, "timing": self.timing,
        }
        return out

    def decisions(self) -> list[str]:
        """Per candidate: 'accepted', 'wrong' (accepted, but its pose is wrong against ground truth),
        or 'rejected: <gate>' (the gate that rejected it)."""
        return [("wrong" if c.wrong else "accepted") if c.accepted else f"rejected: {c.result.gate or 'other'}"
                for c in self.candidates]

    def gate_counts(self) -> dict[str, int]:
        """How many candidates each gate decided ('verified' = accepted)."""
        out: dict[str, int] = {}
        for c in self.candidates:
            key = "verified" if c.accepted else (c.result.gate or "other")
            out[key] = out.get(key, 0) + 1
        return out

    def run_poses(self) -> RunPoses:
        """The run in its own frame ('odom') and, with GPS, each estimate carried into local ENU by its own
        headline alignment (all frames); the GPS carried back by the loop-closed one's Umeyama fit."""
        mo, mc = self.metrics_odometry, self.metrics_optimized
        if mo is None or mc is None:
            return RunPoses(self.odometry, self.optimized, "no GPS")
        odo = self.odometry.transformed(mo.alignment_se2[mo.alignment])
        opt = self.optimized.transformed(mc.alignment_se2[mc.alignment])
        odo.frame = opt.frame = "enu"
        return RunPoses(self.odometry, self.optimized, mc.alignment, odo, opt, mc.reference,
                        mc.reference_in_estimate_frame(),
                        {"odometry": (mo.distance_m, mo.errors_m), "loop-closed": (mc.distance_m, mc.errors_m)},
                        {"odometry": mo.ate_rmse_m, "loop-closed": mc.ate_rmse_m}, self.geodetic_origin)

    def aligned_trajectories(self) -> tuple[Trajectory | None, Trajectory, Trajectory]:
        """(GPS reference, odometry, loop-closed) in local ENU (``run_poses``), or (None, odometry, loop-closed)
        in 'odom' without GPS."""
        p = self.run_poses()
        if p.optimized_enu is None:
            return None, p.odometry, p.optimized
        return p.reference, p.odometry_enu, p.optimized_enu

    def comparison_rows(self) -> list[dict[str, Any]]:
        """One row per trajectory ('odometry', 'loop-closed') with the headline numbers (tables)."""
        rows = []
        for name, m in (("odometry", self.metrics_odometry), ("loop-closed", self.metrics_optimized)):
            row: dict[str, Any] = {"trajectory": name}
            if m is not None:
                row.update(ate_rmse_m=m.ate_rmse_m, ate_max_m=m.ate_max_m, drift_pct=m.drift_pct,
                           drift_deg_per_100m=m.drift_deg_per_100m)
                for seg in m.segments:  # relative pose error per segment length (KITTI style)
                    if seg.n_segments:
                        row[f"rpe_{seg.length_m:.0f}m_pct"] = seg.drift_pct
            rows.append(row)
        return rows


@dataclass
class _SlamState(FrameLoopState):
    """The frame loop's state plus the loop closure's and the graph's (pickled into a checkpoint)."""

    closure: LoopClosure | None = None
    graph: JournaledGraph | None = None
    loops: list[LoopConstraint] = field(default_factory=list)
    """The accepted loops that went into the graph."""
    distances_m: np.ndarray | None = None
    """Per frame: the odometry distance travelled (the keyframe spacing)."""


class SlamPipeline:
    """Radar odometry + loop closure + pose graph over one sequence, built from the whole config."""

    run_kind = "a SLAM run"

    def __init__(self, config: XpressSlamConfig | None = None):
        self.config = config or XpressSlamConfig()
        self.n_loops_so_far = 0
        """Loops in the graph so far during ``run`` (for a progress display)."""
        self.resumed_from_frame: int | None = None

    def run(self, sequence: Sequence, progress: Callable[[int], None] | None = None,
            stop: Callable[[int], bool] | None = None, resume: bytes | None = None) -> SlamResult:
        """Run over every frame of ``sequence``; ``progress(1)`` after each frame.

        ``stop(i)``, asked after frame ``i``, ends the run there when it returns True (a Ctrl-C flag):
        the result holds everything so far (odometry to frame ``i``, the loops, the graph optimised
        as it stands), ``interrupted`` set and a ``checkpoint``. ``resume`` (such a checkpoint, of the
        same sequence and config) continues at the next frame and ends as the uninterrupted run would.
        A KeyboardInterrupt inside a frame ends the run too, without a checkpoint.
        """
        sequence = with_clutter_filter(sequence, self.config.clutter_filter)  # before any stage uses a frame
        sequence = with_found_timing(sequence, self.config)  # the radar's timing, stated or found
        if len(sequence) == 0:
            raise XpressSlamError(f"sequence {sequence.name!r} has no frames")
        state = self._start(sequence, resume)
        started, checkpoint = time.perf_counter() - state.elapsed_s, None
        try:
            for i, frame, step in odometry_steps(sequence, state, PREFETCH_FRAMES):
                state.record(i, step, frame is None)
                self._add_to_graph(state, i)
                if state.closure is not None:
                    self._add_loops(state, self._close_loops(state, i, frame, step))
                checkpoint = frame_boundary(state, i, progress, stop, started)
                if checkpoint is not None:
                    break
            if state.closure is not None:
                self._add_loops(state, state.closure.finish())  # the verifications still in the worker
        except KeyboardInterrupt:  # inside a frame: its state is half-updated, so no checkpoint
            if state.closure is not None:
                state.closure.close()
        except BaseException:
            if state.closure is not None:
                state.closure.close()
            raise
        optimization = self._optimize(state)
        state.timings_s["total"] = time.perf_counter() - started
        result = self._result(sequence, state, optimization, checkpoint)
        self._evaluate(sequence, result)
        log.info("%s: %d frames at %.1f frames/s, %d keyframes, %d/%d loops accepted", sequence.name,
                 result.n_frames, result.frames_per_second, result.n_keyframes, len(result.accepted),
                 len(result.candidates))
        return result

    # ------------------------------------------------------------------ the frame loop's steps
    def _start(self, sequence: Sequence, resume: bytes | None) -> _SlamState:
        """A new state, or the checkpoint's."""
        cfg, stamps = self.config, np.asarray(sequence.stamps_ns, np.int64)
        self.resumed_from_frame = None
        if resume is not None:
            state = restore_state(resume, _SlamState, cfg, sequence, stamps, self.run_kind)
            self.resumed_from_frame = state.next_index
        else:
            closure = LoopClosure(cfg.backend, cfg.place_recognition) if cfg.backend.enabled else None
            state = new_state(_SlamState, cfg, stamps, False, closure=closure,
                              graph=JournaledGraph(PoseGraph(cfg.backend.pose_graph)),
                              distances_m=np.zeros(len(stamps)))
            state.timings_s["graph"] = 0.0
        self.n_loops_so_far = len(state.loops)
        return state

    def _add_to_graph(self, state: _SlamState, i: int) -> None:
        """Frame ``i``'s pose, its odometry edge and the distance travelled."""
        t0, poses = time.perf_counter(), state.poses
        state.graph.add_pose(poses[i])
        if i:
            state.distances_m[i] = state.distances_m[i - 1] + float(np.hypot(*(poses[i][:2, 2] - poses[i - 1][:2, 2])))
            state.graph.add_odometry(i - 1, i, relative_pose(poses[i - 1], poses[i]))
        state.timings_s["graph"] += time.perf_counter() - t0

    def _close_loops(self, state: _SlamState, i: int, frame: RadarFrame | None,
                     step: OdometryStep) -> list[LoopConstraint]:
        """The loop constraints confirmed by now (``LoopClosure.process``); a keyframe's place recognition
        sees its turn deskewed as the odometry registered it."""
        closure, distance = state.closure, state.distances_m[i]
        if frame is not None and step.motion_per_turn is not None and closure.is_keyframe(i, distance):
            frame = replace(frame, image=deskew_image(frame.image, frame.settings, step.motion_per_turn))
        return closure.process(i, frame, step.pose, step.points, distance)

    def _add_loops(self, state: _SlamState, new_loops: list[LoopConstraint]) -> None:
        t0 = time.perf_counter()
        for loop in new_loops:
            state.graph.add_loop(loop.i, loop.j, loop.relative, covariance=loop.covariance)
            state.loops.append(loop)
        if new_loops:
            state.graph.update()  # iSAM2: fold the loop in now (no-op for batch LM)
        self.n_loops_so_far = len(state.loops)
        state.timings_s["graph"] += time.perf_counter() - t0

    # ------------------------------------------------------------------ after the loop
    def _optimize(self, state: _SlamState) -> OptimizationResult:
        t0 = time.perf_counter()
        optimization = state.graph.optimize()
        state.timings_s["optimization"] = time.perf_counter() - t0
        optimization.poses = optimization.poses[:state.next_index]  # (interrupted: the frames done so far)
        return optimization

    def _result(self, sequence: Sequence, state: _SlamState, optimization: OptimizationResult,
                checkpoint: bytes | None) -> SlamResult:
        """The result of the frames done, before its evaluation."""
        n, closure = state.next_index, state.closure
        stamps = state.stamps_ns[:n]
        result = SlamResult(
            sequence.name, Trajectory.from_matrices(stamps, state.poses[:n], frame="odom"),
            Trajectory.from_matrices(stamps, optimization.poses, frame="odom"),
            closure.candidates if closure else [], state.loops, state.graph.graph, optimization,
            _stage_timings(state), closure.n_keyframes if closure else 0, int(state.skipped[:n].sum()),
            int(state.degenerate[:n].sum()), keyframes=sorted(closure.keyframes) if closure else [],
            interrupted=state.interrupted, checkpoint=checkpoint, resumed_from_frame=self.resumed_from_frame,
            bridged=list(state.odometry.judge.bridged))
        if state.interrupted:
            result.notes.append(f"interrupted after frame {n - 1} of {state.n_frames}")
        if closure is not None:
            result.keyframe_points = {k: kf.points for k, kf in closure.keyframes.items()}
            result.map_resolution_m = float(np.median([kf.resolution_m for kf in closure.keyframes.values()])
                                            if closure.keyframes else 0.0)
        return result

    def _evaluate(self, sequence: Sequence, result: SlamResult) -> None:
        """Metrics of both trajectories against GPS; the loops judged by their pose against ground truth."""
        t0 = time.perf_counter()
        gt = getattr(sequence, "ground_truth", None)
        if gt is not None and len(gt) >= 2:
            result.ground_truth = gt.interpolate(result.odometry.stamps_ns)
            result.loop_evaluation = judge_candidates(result.candidates, result.ground_truth, result.keyframes,
                                                      self.config)
        ev = evaluate_run({"odometry": result.odometry, "optimized": result.optimized}, getattr(sequence, "gps", None),
                          getattr(sequence, "geodetic_origin", None), None, self.config.evaluation)
        result.geodetic_origin, result.gps = ev.geodetic_origin, ev.gps_reference
        result.metrics_odometry, result.metrics_optimized = ev.gps.get("odometry"), ev.gps.get("optimized")
        result.notes += ev.notes
        if ev.gps_error is not None:
            log.warning("%s: %s", sequence.name, ev.gps_error)
        result.timings_s["evaluation"] = time.perf_counter() - t0


def _stage_timings(state: _SlamState) -> dict[str, float]:
    """Total seconds per stage: the loop's, the loop closure's and the optimisation's."""
    t = state.timings_s
    lc_t = state.closure.timings if state.closure is not None else None
    return {"read": t["read"], "odometry": t["odometry"],
            "descriptor": lc_t.descriptor_s if lc_t else 0.0,
            "retrieval": lc_t.retrieval_s if lc_t else 0.0,
            "verification": (lc_t.verification_s + lc_t.local_map_s) if lc_t else 0.0,
            "graph": t["graph"], "optimization": t["optimization"], "total": t["total"]}


def judge_candidates(candidates: list[LoopCandidate], truth: Trajectory, keyframes: list[int],
                     config: XpressSlamConfig) -> LoopEvaluation:
    """The loop evaluation against the true poses at the frame stamps; each candidate gets its true
    distance and pose error, and ``wrong`` when it was accepted with a wrong pose."""
    rel = np.array([c.result.relative if c.result.relative is not None else np.full((3, 3), np.nan)
                    for c in candidates]).reshape(-1, 3, 3)
    ev, err_m, err_deg = evaluate_loops(
        np.array([c.query_frame for c in candidates], np.int64), np.array([c.match_frame for c in candidates], np.int64),
        rel, np.array([c.accepted for c in candidates], bool), truth.se2(), np.array(keyframes, np.int64),
        config.backend.candidates.recent_window_frames, config.evaluation.loops)
    wrong = is_wrong(np.nan_to_num(err_m, nan=np.inf), np.nan_to_num(err_deg, nan=np.inf))
    for k, c in enumerate(candidates):
        c.true_distance_m = float(np.hypot(truth.x[c.query_frame] - truth.x[c.match_frame],
                                           truth.y[c.query_frame] - truth.y[c.match_frame]))
        c.true_error_m, c.true_error_deg = float(err_m[k]), float(err_deg[k])
        c.wrong = bool(c.accepted and wrong[k])
    return ev


def run_slam(sequence: Sequence, config: XpressSlamConfig | None = None,
             progress: Callable[[int], None] | None = None) -> SlamResult:
    """``SlamPipeline(config).run(sequence, progress)``."""
    return SlamPipeline(config).run(sequence, progress)
