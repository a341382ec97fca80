"""The full SLAM pipeline: odometry -> keyframes -> loop candidates -> verification -> pose graph.

``SlamPipeline(config).run(sequence)`` reads as its list of steps and returns a ``SlamResult``: the
odometry-only trajectory, the optimised one, every loop candidate with its decision, the per-stage
timings and both trajectories' metrics against GPS. Writing the run folder is a separate step
(``xpress_slam.io.slam_results.write_slam_run``), so the pipeline itself does no file I/O.
"""

from __future__ import annotations

import logging
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np

from .backend.loop_closure import LoopCandidate, LoopClosure, LoopConstraint
from .backend.pose_graph import OptimizationResult, PoseGraph
from .checkpoint import JournaledGraph, dumps_state, loads_state
from .config import XpressSlamConfig
from .datasets.filtered import with_clutter_filter
from .errors import FrameReadError, XpressSlamError
from .evaluation.loops import LoopEvaluation, evaluate_loops, is_wrong
from .evaluation.trajectory import TrajectoryMetrics, default_origin, evaluate_trajectory, gps_reference
from .geometry import relative_pose
from .odometry import RadarOdometry
from .odometry.deskew import deskew_image
from .types import RadarFrame, Sequence, Trajectory

log = logging.getLogger(__name__)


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
    source: dict[str, Any] | None = None
    """Where the frames came from ({'path', 'format'}), set by the caller for metrics.json and ``--resume``."""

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
            "resumed_from_frame": self.resumed_from_frame, "source": self.source,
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

    def aligned_trajectories(self) -> tuple[Trajectory | None, Trajectory, Trajectory]:
        """(GPS reference, odometry, loop-closed), the estimates carried into local ENU by their own
        headline alignment (all frames), or (None, odometry, loop-closed) in 'odom' without GPS."""
        mo, mc = self.metrics_odometry, self.metrics_optimized
        if mo is None or mc is None:
            return None, self.odometry, self.optimized
        odo = self.odometry.transformed(mo.alignment_se2[mo.alignment])
        opt = self.optimized.transformed(mc.alignment_se2[mc.alignment])
        odo.frame = opt.frame = "enu"
        return mc.reference, odo, opt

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


class SlamPipeline:
    """Radar odometry + loop closure + pose graph over one sequence, built from the whole config."""

    def __init__(self, config: XpressSlamConfig | None = None):
        self.config = config or XpressSlamConfig()
        self.n_loops_so_far = 0
        """Loops in the graph so far during ``run`` (for a progress display)."""

    def run(self, sequence: Sequence, progress: Callable[[int], None] | None = None,
            stop: Callable[[int], bool] | None = None, resume: bytes | None = None) -> SlamResult:
        """Run over every frame of ``sequence``; ``progress(1)`` after each frame.

        ``stop(i)``, asked after frame ``i``, ends the run there when it returns True (a Ctrl-C flag):
        the result holds everything so far (odometry to frame ``i``, the loops, the graph optimised
        as it stands), ``interrupted`` set and a ``checkpoint``. ``resume`` (such a checkpoint, of the
        same sequence and config) continues at the next frame and ends as the uninterrupted run would.
        A KeyboardInterrupt inside a frame ends the run too, without a checkpoint.
        """
        cfg = self.config
        sequence = with_clutter_filter(sequence, cfg.clutter_filter)  # before any stage uses a frame
        bcfg = cfg.backend
        n = len(sequence)
        if n == 0:
            raise XpressSlamError(f"sequence {sequence.name!r} has no frames")
        stamps = np.asarray(sequence.stamps_ns, np.int64)
        odometry = RadarOdometry(cfg.odometry, cfg.points)
        closure = LoopClosure(bcfg, cfg.place_recognition) if bcfg.enabled else None
        graph = JournaledGraph(PoseGraph(bcfg.pose_graph))
        poses = np.zeros((n, 3, 3))
        loops: list[LoopConstraint] = []
        t_read = t_odo = t_graph = 0.0
        n_skipped = n_degenerate = 0
        distances = np.zeros(n)
        t_start = time.perf_counter()
        # -- interrupt and resume (state at a frame boundary) --
        start, elapsed_before, interrupted, checkpoint = 0, 0.0, False, None
        if resume is not None:
            state = _restore(resume, sequence, stamps, cfg)
            start, elapsed_before = state.next_index, state.elapsed_s
            odometry, closure, graph, loops = state.odometry, state.closure, state.graph, state.loops
            poses[:start] = state.poses
            t_read, t_odo, t_graph = state.t_read, state.t_odo, state.t_graph
            n_skipped, n_degenerate = state.n_skipped, state.n_degenerate
            distances[:start] = state.distances
            log.info("%s: resuming at frame %d of %d", sequence.name, start, n)
        n_done = start

        def read(k: int):
            try:
                return sequence[k]
            except FrameReadError as exc:
                log.warning("%s; skipped", exc)
                return None

        def add_loops(new_loops: list[LoopConstraint]) -> None:
            nonlocal t_graph
            t = time.perf_counter()
            for loop in new_loops:
                graph.add_loop(loop.i, loop.j, loop.relative)
                loops.append(loop)
            if new_loops:
                graph.update()  # iSAM2: fold the loop in now (no-op for batch LM)
            self.n_loops_so_far = len(loops)
            t_graph += time.perf_counter() - t

        held: dict[int, RadarFrame | None] = {}
        closure_closed = False
        """Frames registered but not settled yet (``odometry.settled``): the loop closure takes each frame
        with its final points once the odometry settles it."""

        def close_settled(settled: list) -> None:
            for f in settled:
                poses[f.index] = f.pose
                if f.index:
                    distances[f.index] = distances[f.index - 1] + float(np.hypot(*(poses[f.index][:2, 2] -
                                                                                 poses[f.index - 1][:2, 2])))
                graph.add_pose(poses[f.index])
                if f.index:
                    graph.add_odometry(f.index - 1, f.index, relative_pose(poses[f.index - 1], poses[f.index]))
                if f.index not in held and f.index < n and f.points is not None:  # resumed: read it again
                    held[f.index] = read(f.index)
                frame = held.pop(f.index, None)
                if closure is None or closure_closed:
                    continue
                if frame is not None and f.motion_per_turn is not None and \
                        closure.is_keyframe(f.index, distances[f.index]):  # the place recognition sees the deskewed turn
                    frame = replace(frame, image=deskew_image(frame.image, frame.settings, f.motion_per_turn))
                points = np.zeros((0, 2)) if f.points is None else f.points
                add_loops(closure.process(f.index, frame, poses[f.index], points, distances[f.index]))

        # reading and decoding the next frame (cv2 releases the GIL) overlaps with this frame's work
        pool = ThreadPoolExecutor(max_workers=1) if bcfg.prefetch_frames else None
        pending = pool.submit(read, start) if pool is not None else None
        try:
            for i in range(start, n):
                t0 = time.perf_counter()
                if pool is not None:
                    frame = pending.result()
                    if i + 1 < n:
                        pending = pool.submit(read, i + 1)
                else:
                    frame = read(i)
                t1 = time.perf_counter()
                if frame is None:
                    poses[i] = odometry.register_missing(int(stamps[i]))
                    n_skipped += 1
                else:
                    step = odometry.register_frame(frame)
                    poses[i] = step.pose
                    n_degenerate += int(step.degenerate)
                t2 = time.perf_counter()
                held[i] = frame
                t3 = time.perf_counter()
                close_settled(odometry.settled())
                t_read += t1 - t0
                t_odo += t2 - t1
                t_graph += t3 - t2
                if progress is not None:
                    progress(1)
                n_done = i + 1
                if stop is not None and n_done < n and stop(i):
                    interrupted = True
                    checkpoint = dumps_state(_PipelineState(
                        cfg, n_done, stamps, poses[:n_done].copy(), odometry, closure, graph, loops,
                        distances[:n_done].copy(),
                        n_skipped, n_degenerate, t_read, t_odo, t_graph,
                        elapsed_before + time.perf_counter() - t_start))
                    break
        except KeyboardInterrupt:  # inside a frame: its state is half-updated, so no checkpoint
            interrupted = True
            if closure is not None:
                closure.close()
                closure_closed = True
        except BaseException:
            if closure is not None:
                closure.close()
            raise
        if pool is not None:
            pool.shutdown(wait=True)
        close_settled(odometry.flush())  # the frames still held (after an interrupt: their poses only)
        if closure is not None:
            add_loops(closure.finish())  # the verifications still running in the worker
        t5 = time.perf_counter()
        optimization = graph.optimize()
        t6 = time.perf_counter()
        if interrupted:  # the frames done so far
            stamps, poses = stamps[:n_done], poses[:n_done]
            optimization.poses = optimization.poses[:n_done]
        odom_traj = Trajectory.from_matrices(stamps, poses, frame="odom")
        opt_traj = Trajectory.from_matrices(stamps, optimization.poses, frame="odom")
        lc_t = closure.timings if closure is not None else None
        timings = {"read": t_read, "odometry": t_odo,
                   "descriptor": lc_t.descriptor_s if lc_t else 0.0,
                   "retrieval": lc_t.retrieval_s if lc_t else 0.0,
                   "verification": (lc_t.verification_s + lc_t.local_map_s) if lc_t else 0.0,
                   "graph": t_graph, "optimization": t6 - t5, "total": elapsed_before + t6 - t_start}

        result = SlamResult(sequence.name, odom_traj, opt_traj, closure.candidates if closure else [], loops,
                            graph.graph, optimization, timings, closure.n_keyframes if closure else 0, n_skipped,
                            n_degenerate, keyframes=sorted(closure.keyframes) if closure else [],
                            interrupted=interrupted, checkpoint=checkpoint,
                            resumed_from_frame=start if resume is not None else None)
        if interrupted:
            result.notes.append(f"interrupted after frame {n_done - 1} of {n}")
        if closure is not None:
            result.keyframe_points = {k: kf.points for k, kf in closure.keyframes.items()}
            result.map_resolution_m = float(np.median([kf.resolution_m for kf in closure.keyframes.values()])
                                            if closure.keyframes else 0.0)
        t7 = time.perf_counter()
        self._evaluate(sequence, result)
        timings["evaluation"] = time.perf_counter() - t7
        log.info("%s: %d frames at %.1f frames/s, %d keyframes, %d/%d loops accepted", sequence.name,
                 result.n_frames, result.frames_per_second, result.n_keyframes, len(result.accepted), len(result.candidates))
        return result

    def _evaluate(self, sequence: Sequence, result: SlamResult) -> None:
        """Metrics of both trajectories against GPS; the loops judged by their pose against ground truth."""
        cfg = self.config
        gt = getattr(sequence, "ground_truth", None)
        if gt is not None and len(gt) >= 2:
            truth = gt.interpolate(result.odometry.stamps_ns)
            result.ground_truth = truth
            cands = result.candidates
            rel = np.array([c.result.relative if c.result.relative is not None else np.full((3, 3), np.nan)
                            for c in cands]).reshape(-1, 3, 3)
            ev, err_m, err_deg = evaluate_loops(
                np.array([c.query_frame for c in cands], np.int64), np.array([c.match_frame for c in cands], np.int64),
                rel, np.array([c.accepted for c in cands], bool), truth.se2(), np.array(result.keyframes, np.int64),
                cfg.backend.candidates.recent_window_frames, cfg.evaluation.loops)
            result.loop_evaluation = ev
            wrong = is_wrong(np.nan_to_num(err_m, nan=np.inf), np.nan_to_num(err_deg, nan=np.inf), cfg.evaluation.loops)
            for k, c in enumerate(cands):
                c.true_distance_m = float(np.hypot(truth.x[c.query_frame] - truth.x[c.match_frame],
                                                   truth.y[c.query_frame] - truth.y[c.match_frame]))
                c.true_error_m, c.true_error_deg = float(err_m[k]), float(err_deg[k])
                c.wrong = bool(c.accepted and wrong[k])
        gps = getattr(sequence, "gps", None)
        if gps is None or len(gps) < 2:
            result.notes.append("no GPS: trajectories not evaluated")
            return
        origin = getattr(sequence, "geodetic_origin", None)
        try:
            result.geodetic_origin = default_origin(gps, origin)
            result.gps = gps_reference(gps, origin, result.odometry.stamps_ns, cfg.evaluation)
            result.metrics_odometry = evaluate_trajectory(result.odometry, gps, origin, cfg.evaluation)
            result.metrics_optimized = evaluate_trajectory(result.optimized, gps, origin, cfg.evaluation)
        except XpressSlamError as exc:
            log.warning("%s: evaluation against GPS failed: %s", sequence.name, exc)
            result.notes.append(f"evaluation failed: {exc}")


@dataclass
class _PipelineState:
    """What ``SlamPipeline.run`` needs to continue after a frame (pickled into a checkpoint)."""

    config: XpressSlamConfig
    next_index: int
    stamps_ns: np.ndarray
    poses: np.ndarray
    odometry: RadarOdometry
    closure: LoopClosure | None
    graph: JournaledGraph
    loops: list[LoopConstraint]
    distances: np.ndarray
    """The odometry distance travelled at each frame done."""
    n_skipped: int
    n_degenerate: int
    t_read: float
    t_odo: float
    t_graph: float
    elapsed_s: float


def _restore(data: bytes, sequence: Sequence, stamps: np.ndarray, config: XpressSlamConfig) -> _PipelineState:
    """The state of a checkpoint, checked to be of this sequence and config (XpressSlamError if not)."""
    try:
        state = loads_state(data)
    except ValueError as exc:
        raise XpressSlamError(f"cannot resume: {exc}") from None
    if not isinstance(state, _PipelineState):
        raise XpressSlamError("cannot resume: the checkpoint is not of a SLAM run")
    if len(state.stamps_ns) != len(stamps) or not np.array_equal(state.stamps_ns, stamps):
        raise XpressSlamError(f"cannot resume: the checkpoint is of other frames than those of {sequence.name!r} "
                              f"({len(state.stamps_ns)} frames then, {len(stamps)} now)")
    if state.config != config:
        raise XpressSlamError("cannot resume: the checkpoint was made with another config (resume with the run "
                              "folder's config.yaml)")
    return state


def run_slam(sequence: Sequence, config: XpressSlamConfig | None = None,
             progress: Callable[[int], None] | None = None) -> SlamResult:
    """``SlamPipeline(config).run(sequence, progress)``."""
    return SlamPipeline(config).run(sequence, progress)
