"""The frame loop: radar odometry over a sequence's frames, as KISS-ICP's ``OdometryPipeline``.

``odometry_steps`` is the one source every frame loop draws from: it reads each frame in order
(``frames.FrameReader``; an unreadable frame is logged once and bridged by
``RadarOdometry.register_missing``), registers it and yields ``(index, frame, step)`` with the turn's
final pose and points. ``OdometryPipeline.run`` is its plain loop; ``SlamPipeline.run`` holds its own.
``stop(i)``, asked after frame ``i`` (a Ctrl-C flag), ends a run at that frame boundary with a
checkpoint that ``run(resume=...)`` continues from, to the result the uninterrupted run gives; a
KeyboardInterrupt inside a frame ends the run too, without a checkpoint.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Iterator

import numpy as np

from ..checkpoint import dumps_state, loads_state
from ..datasets.filtered import with_clutter_filter
from ..errors import XpressSlamError
from ..frames import FrameReader
from ..types import RadarFrame, Sequence, Trajectory
from .radar_odometry import OdometryStep, RadarOdometry
from .timed import with_found_timing

if TYPE_CHECKING:
    from ..config import XpressSlamConfig

log = logging.getLogger(__name__)

STEP_TIMINGS = ("points", "priors", "registration", "total")
"""The per-frame timings of ``OdometryStep.timings_ms`` an odometry run keeps."""


@dataclass
class OdometryResult:
    """An odometry run over a sequence: one pose per frame stamp, counts and timings."""

    trajectory: Trajectory
    n_degenerate: int
    n_skipped: int
    timings_ms: dict[str, np.ndarray]
    """Per registered frame: 'points', 'priors', 'registration', 'total' (ms)."""
    degenerate: np.ndarray
    """(N,) bool per frame stamp: a prediction because of too few points or a refused registration."""
    skipped: np.ndarray
    """(N,) bool per frame stamp: the frame could not be read."""
    n_points: np.ndarray
    """(N,) points extracted per frame (0 for skipped frames)."""
    yaw_prior_rad: np.ndarray
    """(N,) yaw prior per frame (NaN when not used)."""
    points: list[np.ndarray] | None = None
    """Per frame (N_i, 2) vessel-frame points when ``keep_points`` was asked for (empty for skipped)."""
    interrupted: bool = False
    """Stopped before the last frame (``stop``); every array ends at the last frame registered."""
    checkpoint: bytes | None = None
    """The run's state after the last frame of a run stopped by ``stop`` (for ``run(resume=...)``)."""
    bridged: list[tuple[int, int, str]] = field(default_factory=list)
    """(frame index, stamp ns, reason) of every turn whose pose is a prediction across it (unreadable turns:
    'missing'; the others judged by ``odometry.turn_judge``)."""

    @property
    def n_frames(self) -> int:
        return len(self.trajectory)

    def summary(self) -> dict[str, Any]:
        """JSON-ready counts and median timings."""
        out: dict[str, Any] = {"n_frames": self.n_frames, "n_degenerate": self.n_degenerate,
                               "n_skipped": self.n_skipped, "interrupted": self.interrupted,
                               "bridged_turns": [{"frame": i, "stamp_ns": t, "reason": r} for i, t, r in self.bridged
                                                 if r != "missing"],
                                       "mean_points": float(np.mean(self.n_points)) if len(self.n_points) else 0.0}
        for k, v in self.timings_ms.items():
            out[f"median_{k}_ms"] = float(np.median(v)) if len(v) else float("nan")
        return out


@dataclass
class FrameLoopState:
    """What a run has done up to a frame boundary: what its result is made of, and what a checkpoint holds."""

    config: Any
    stamps_ns: np.ndarray
    odometry: RadarOdometry
    poses: np.ndarray
    """(N, 3, 3) odometry pose per frame stamp (rows from ``next_index`` on not yet filled)."""
    degenerate: np.ndarray
    skipped: np.ndarray
    n_points: np.ndarray
    yaw_prior_rad: np.ndarray
    step_timings_ms: dict[str, list[float]]
    points: list[np.ndarray] | None = None
    timings_s: dict[str, float] = field(default_factory=dict)
    """Total seconds per stage of the loop ('read': waiting for the frame, 'odometry', ...)."""
    next_index: int = 0
    elapsed_s: float = 0.0
    """Seconds the run had taken when this state was saved (a checkpoint's; 0 for a new run)."""

    @property
    def n_frames(self) -> int:
        return len(self.stamps_ns)

    @property
    def interrupted(self) -> bool:
        return self.next_index < self.n_frames

    def record(self, i: int, step: OdometryStep, skipped: bool) -> None:
        """Frame ``i``'s step into the run's arrays."""
        self.poses[i], self.degenerate[i], self.skipped[i] = step.pose, step.degenerate and not skipped, skipped
        self.n_points[i], self.yaw_prior_rad[i] = step.n_points, step.yaw_prior_rad
        if not skipped:
            for k, times in self.step_timings_ms.items():
                times.append(step.timings_ms.get(k, 0.0))
        if self.points is not None:
            self.points.append(step.points)
        self.next_index = i + 1


def new_state(state_type: type[FrameLoopState], config: Any, stamps: np.ndarray, keep_points: bool,
              **extra: Any) -> FrameLoopState:
    """A run's state before its first frame."""
    n = len(stamps)
    return state_type(config, stamps, RadarOdometry(config.odometry, config.points), np.zeros((n, 3, 3)),
                      np.zeros(n, bool), np.zeros(n, bool), np.zeros(n, np.int64), np.full(n, np.nan),
                      {k: [] for k in STEP_TIMINGS}, [] if keep_points else None, {"read": 0.0, "odometry": 0.0},
                      **extra)


def restore_state(data: bytes, state_type: type[FrameLoopState], config: Any, sequence: Sequence,
                  stamps: np.ndarray, run_kind: str) -> FrameLoopState:
    """The state of a checkpoint, checked to be of this kind of run, sequence and config."""
    try:
        state = loads_state(data)
    except ValueError as exc:
        raise XpressSlamError(f"cannot resume: {exc}") from None
    if type(state) is not state_type:
        raise XpressSlamError(f"cannot resume: the checkpoint is not of {run_kind}")
    if len(state.stamps_ns) != len(stamps) or not np.array_equal(state.stamps_ns, stamps):
        raise XpressSlamError(f"cannot resume: the checkpoint is of other frames than those of {sequence.name!r} "
                              f"({len(state.stamps_ns)} frames then, {len(stamps)} now)")
    if state.config != config:
        raise XpressSlamError("cannot resume: the checkpoint was made with another config (resume with the run "
                              "folder's config.yaml)")
    log.info("%s: resuming at frame %d of %d", sequence.name, state.next_index, state.n_frames)
    return state


def odometry_steps(sequence: Sequence, state: FrameLoopState,
                   prefetch: bool = False) -> Iterator[tuple[int, RadarFrame | None, OdometryStep]]:
    """Each frame from ``state.next_index`` on, read and registered: (index, frame or None, final step);
    the time spent reading and registering is added to ``state.timings_s``."""
    odometry, timings = state.odometry, state.timings_s
    with FrameReader(sequence, state.next_index, prefetch) as reader:
        for i in range(state.next_index, state.n_frames):
            t0 = time.perf_counter()
            frame = reader.read(i)
            t1 = time.perf_counter()
            if frame is None:
                step = odometry.register_missing(int(state.stamps_ns[i]), i)
            else:
                step = odometry.register_frame(frame)
            timings["read"] += t1 - t0
            timings["odometry"] += time.perf_counter() - t1
            yield i, frame, step


class OdometryPipeline:
    """Radar odometry over every frame of a sequence."""

    run_kind = "an odometry run"

    def __init__(self, config: XpressSlamConfig | None = None, keep_points: bool = False, prefetch: bool = False):
        if config is None:
            from ..config import XpressSlamConfig

            config = XpressSlamConfig()
        self.config = config
        self.keep_points = keep_points
        self.prefetch = prefetch
        """Read the next frame in a worker thread while this one is registered."""
        self.resumed_from_frame: int | None = None
        """The first frame of the last ``run`` when it continued a checkpoint."""

    def run(self, sequence: Sequence, progress: Callable[[int], None] | None = None,
            stop: Callable[[int], bool] | None = None, resume: bytes | None = None) -> OdometryResult:
        """Register every frame of ``sequence`` (or, with ``resume``, those after the checkpoint's)."""
        sequence = with_clutter_filter(sequence, self.config.clutter_filter)  # before any stage sees a frame
        sequence = with_found_timing(sequence, self.config)  # the radar's timing, stated or found
        stamps = np.asarray(sequence.stamps_ns, np.int64)
        state = (restore_state(resume, FrameLoopState, self.config, sequence, stamps, self.run_kind) if resume
                 else new_state(FrameLoopState, self.config, stamps, self.keep_points))
        self.resumed_from_frame = state.next_index if resume is not None else None
        started = time.perf_counter() - state.elapsed_s
        checkpoint = None
        try:
            for i, frame, step in odometry_steps(sequence, state, self.prefetch):
                state.record(i, step, frame is None)
                if progress is not None:
                    progress(1)
                if stop is not None and i + 1 < state.n_frames and stop(i):
                    state.elapsed_s = time.perf_counter() - started
                    checkpoint = dumps_state(state)
                    break
        except KeyboardInterrupt:  # inside a frame: its state is half-updated, so no checkpoint
            pass
        result = odometry_result(state)
        result.checkpoint = checkpoint
        return result


def odometry_result(state: FrameLoopState) -> OdometryResult:
    """The odometry of the frames a run has done (all of them unless it was interrupted)."""
    n = state.next_index
    if state.interrupted:
        log.warning("odometry interrupted after %d frames", n)
    odo = state.odometry
    if odo.n_degenerate or odo.n_missing:
        log.warning("odometry: %d turns bridged and %d unreadable of %d", odo.n_degenerate, odo.n_missing, n)
    return OdometryResult(
        Trajectory.from_matrices(state.stamps_ns[:n], state.poses[:n], frame="odom"),
        int(state.degenerate[:n].sum()), int(state.skipped[:n].sum()),
        {k: np.asarray(v) for k, v in state.step_timings_ms.items()}, state.degenerate[:n], state.skipped[:n],
        state.n_points[:n], state.yaw_prior_rad[:n], state.points[:n] if state.points is not None else None,
        state.interrupted, bridged=list(odo.judge.bridged))


def check_usable_frames(name: str, n_frames: int, n_skipped: int, n_degenerate: int, max_share: float,
                        complete: bool = True) -> None:
    """XpressSlamError when no frame of a run was usable (unreadable or degenerate), or, for a complete
    run, when more than ``max_share`` of them were not: its trajectory would be guesses."""
    bad = n_skipped + n_degenerate
    if n_frames == 0 or bad < n_frames and (not complete or bad <= max_share * n_frames):
        return
    what = f"{n_skipped} unreadable and {n_degenerate} degenerate (too few radar points)"
    if bad >= n_frames:
        raise XpressSlamError(f"{name}: no usable frame: all {n_frames} are {what}")
    raise XpressSlamError(f"{name}: {bad} of {n_frames} frames ({100.0 * bad / n_frames:.0f} %) are {what}, "
                          f"more than odometry.max_unusable_share = {max_share:g}")


def run_odometry(sequence: Sequence, config: XpressSlamConfig, progress: Callable[[int], None] | None = None,
                 keep_points: bool = False, stop: Callable[[int], bool] | None = None) -> OdometryResult:
    """``OdometryPipeline(config, keep_points).run(sequence, progress, stop)``."""
    return OdometryPipeline(config, keep_points).run(sequence, progress, stop)
