"""Scan-to-map radar odometry, in the shape of ``kiss_icp.KissICP``: ``register_frame`` takes a radar
turn and returns its final pose and points (the first turn defines the world, 'odom').

Its parts, each in its own module:

* ``radar.points``: the image -> 2-D points (the leading edges of echoes) with their bearings;
* ``priors.ImagePriors``: the initial guess of the motion since the previous turn (polar yaw and phase
  correlation on downsampled images);
* ``continuous``: each point placed at the pose its spoke was swept from, by the motion the priors
  guessed (continuous time within the turn); KISS-ICP's registration of those points against the local
  map; the points enter the map as placed, at once (no settling lag);
* ``turn_judge.TurnJudge``: a blank, saturated or noise turn, one with too few points, too little
  overlap with the map or a pose the ship cannot reach is bridged like a missing turn.

From KISS-ICP: the voxel map (``VoxelHashMap``, points added at their pose, far ones dropped), the
rigid registration, the adaptive threshold (the kernel's scale follows the deviation of the
registrations from the prediction) and the Geman-McClure kernel. Sizes from the radar's geometry
(MOANA Island: 3.25 m/px): the map voxel is 4 px (13 m), about the spacing of 0.35 deg azimuth bins
at 2 km; the kernel's scale starts at 3 px and never drops below one pixel.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np
from kiss_icp.mapping import VoxelHashMap
from kiss_icp.pybind import kiss_icp_pybind
from kiss_icp.registration import Registration
from kiss_icp.voxelization import voxel_down_sample

from ..geometry import points_to_3d, se2, se2_inverse, se2_params, se2_to_se3, se3_to_se2
from ..radar.config import PointsConfig
from ..radar.points import points_from_polar, polar_image, voxel_subsample_index
from ..radar.polar import range_mask
from ..types import RadarFrame, RadarSettings
from .config import OdometryConfig
from .continuous import MapIndex, TurnEstimate, data_terms, points_at_stamp, twist_between
from .deskew import se2_exp
from .priors import ImagePriors, PriorGuess
from .turn_judge import TurnJudge

log = logging.getLogger(__name__)

@dataclass
class OdometryStep:
    """One turn through the odometry: final, nothing about it changes later."""

    index: int
    stamp_ns: int
    pose: np.ndarray
    """3x3 SE(2) world pose of the vessel at the stamp (world = the first turn's pose)."""
    points: np.ndarray
    """(N, 2) the turn's points in the vessel frame at the stamp, each moved by its own spoke's pose: what
    went into the map and what the loop closure gets (empty for a bridged turn)."""
    motion_per_turn: np.ndarray | None
    """3x3 SE(2) motion over one antenna turn as registered (None: no intra-scan motion, or bridged); it
    deskews the turn's image too (``odometry.deskew.deskew_image``)."""
    bridged: str | None = None
    """Why the turn's pose is a prediction across it (missing, or judged by ``TurnJudge``); None: registered."""
    yaw_prior_rad: float = float("nan")
    """The polar cross-correlation yaw since the previous good turn, NaN when not available or not trusted."""
    n_points: int = 0
    n_matched: int = 0
    """Points with a map point within the correspondence distance."""
    information: np.ndarray | None = None
    """(6, 6) the registration's information on (pose, twist) from the points (``TurnEstimate``)."""
    timings_ms: dict[str, float] = field(default_factory=dict)

    @property
    def degenerate(self) -> bool:
        """The pose is a prediction, not a registration."""
        return self.bridged is not None


class _RecordedThreshold:
    """KISS-ICP's adaptive threshold (a C++ object) keeping the model deviations it was given, so that a
    checkpoint rebuilds it exactly by replaying them."""

    def __init__(self, **params: float):
        self.params = params
        self.deviations: list[np.ndarray] = []
        self._impl = kiss_icp_pybind._AdaptiveThreshold(**params)

    def sigma(self) -> float:
        return float(self._impl._compute_threshold())

    def update(self, model_deviation: np.ndarray) -> None:
        self.deviations.append(np.array(model_deviation, float))
        self._impl._update_model_deviation(model_deviation=model_deviation)

    def __getstate__(self) -> dict:
        return {"params": self.params, "deviations": self.deviations}

    def __setstate__(self, state: dict) -> None:
        self.__init__(**state["params"])
        for deviation in state["deviations"]:
            self.update(deviation)


class RadarOdometry:
    """Stateful radar odometry; build it once per sequence from its config sections."""

    def __init__(self, config: OdometryConfig | None = None, points_config: PointsConfig | None = None):
        self.config = config or OdometryConfig()
        self.points_config = points_config or PointsConfig()
        self.pose = np.eye(3)
        """The last good turn's pose."""
        self.velocity = np.zeros(3)
        """(vx, vy, vyaw) per second in the vessel frame (constant-velocity model)."""
        self.velocity_known = False
        self.last_stamp_ns: int | None = None
        self.priors = ImagePriors(self.config)
        self.judge = TurnJudge(self.config.min_points)
        self.n_frames = 0
        self._first: tuple[np.ndarray, np.ndarray] | None = None
        """The first turn's points and spoke times, kept until the second gives the motion to place them."""
        self._registration = self._new_registration()
        self._map: VoxelHashMap | None = None
        self._map_params: dict[str, float] = {}
        self._threshold: _RecordedThreshold | None = None
        self._settings: RadarSettings | None = None

    @property
    def n_degenerate(self) -> int:
        """Turns bridged by the judge (missing turns not included)."""
        return sum(1 for _, _, reason in self.judge.bridged if reason != "missing")

    @property
    def n_missing(self) -> int:
        return sum(1 for _, _, reason in self.judge.bridged if reason == "missing")

    def register_missing(self, stamp_ns: int, index: int = -1) -> OdometryStep:
        """A turn that could not be read: its constant-velocity pose from the last good turn, whose state
        stays (pose, stamp, velocity, prior image), so the next good turn registers across the gap."""
        return self._bridge(index, int(stamp_ns), "missing", {})

    def register_frame(self, frame: RadarFrame) -> OdometryStep:
        """Register one radar turn; returns its final pose and points."""
        t0 = time.perf_counter()
        if self._map is None:
            self._setup(frame.settings)
        polar, geo = polar_image(frame, self.points_config)
        seen, bearing = points_from_polar(polar, geo, self.points_config, return_bearing=True)
        time_turns = (frame.settings.spoke_time_turns(bearing) if self._compensates(frame.settings)
                      else np.zeros(len(seen)))
        t1 = time.perf_counter()
        reason = self.judge.judge_image(frame.image, self._swept(frame), len(seen))
        if reason is not None:
            return self._bridge(frame.index, frame.stamp_ns, reason, {"points": (t1 - t0) * 1e3})
        dt = self._dt_s(frame.stamp_ns)
        predicted = self._predicted(dt)
        guess = self.priors.guess(frame, dt, predicted, self.velocity_known)
        t2 = time.perf_counter()
        if self.last_stamp_ns is None:  # the first turn: it defines the world
            self._first = (seen, time_turns)
            estimate = TurnEstimate(np.eye(3), np.zeros(3), seen, len(seen), len(seen), 0.0, np.zeros((6, 6)))
        else:
            estimate = self._register(seen, time_turns, guess, dt, frame.settings)
            reason = self.judge.judge_registration(estimate.n_registered, estimate.n_matched, estimate.pose,
                                                   self.pose @ predicted if self.velocity_known else None,
                                                   dt / frame.settings.rotation_period_s, self.pose @ guess.delta)
            if reason is not None:
                return self._bridge(frame.index, frame.stamp_ns, reason, {"points": (t1 - t0) * 1e3})
        t3 = time.perf_counter()
        registered = self.last_stamp_ns is not None
        per_turn = se2_exp(estimate.twist) if self._compensates(frame.settings) and registered else None
        self._accept(estimate, guess, frame, dt, per_turn)
        timings = {"points": (t1 - t0) * 1e3, "priors": (t2 - t1) * 1e3, "registration": (t3 - t2) * 1e3,
                   "total": (time.perf_counter() - t0) * 1e3}
        return OdometryStep(frame.index, int(frame.stamp_ns), estimate.pose.copy(), estimate.points, per_turn,
                            None, guess.yaw_rad, len(seen), estimate.n_matched, estimate.information, timings)

    # ------------------------------------------------------------------ the parts of a turn
    def _new_registration(self) -> Registration:
        c = self.config
        return Registration(c.max_num_iterations, c.convergence_criterion, c.max_threads)

    def _setup(self, settings: RadarSettings) -> None:
        c, res = self.config, settings.resolution_m
        self._settings = settings
        self._map_params = {"voxel_size": float(c.voxel_size_m or 4.0 * res),
                            "max_distance": float(c.map_max_distance_m or settings.max_range_m),
                            "max_points_per_voxel": int(c.max_points_per_voxel)}
        self._map = VoxelHashMap(**self._map_params)
        self._threshold = _RecordedThreshold(initial_threshold=float(c.initial_threshold_m or 3.0 * res),
                                             min_motion_th=float(c.min_motion_m), max_range=float(settings.max_range_m))

    def _compensates(self, settings: RadarSettings) -> bool:
        """Whether the turn's points are placed at their spokes' poses (the images have intra-scan motion)."""
        return self.config.deskew and settings.intra_scan_motion

    def _swept(self, frame: RadarFrame) -> np.ndarray:
        """The image's pixels inside the radar's range annulus."""
        s = frame.settings
        return range_mask(frame.image.shape[0], s.resolution_m * s.image_size_px / frame.image.shape[0],
                          float(s.min_range_m), float(s.max_range_m))

    def _sigma(self) -> float:
        return max(self._threshold.sigma(), float(self.config.min_threshold_m or self._settings.resolution_m))

    def _dt_s(self, stamp_ns: int) -> float:
        return 0.0 if self.last_stamp_ns is None else (int(stamp_ns) - self.last_stamp_ns) * 1e-9

    def _predicted(self, dt_s: float) -> np.ndarray:
        v = self.velocity * dt_s
        return se2(v[0], v[1], v[2])

    def _register(self, seen: np.ndarray, time_turns: np.ndarray, guess: PriorGuess, dt: float,
                  settings: RadarSettings) -> TurnEstimate:
        """KISS-ICP's registration of the turn's points, each placed at its spoke's pose by the guessed
        motion, against the map; with the matches and information the points give at the solution."""
        start = self.pose @ guess.delta
        twist = twist_between(self.pose, start, dt / settings.rotation_period_s)
        placed = points_at_stamp(seen, time_turns, twist)
        keep = voxel_subsample_index(placed, settings.resolution_m)
        sigma = self._sigma()
        pose = se3_to_se2(np.asarray(self._registration.align_points_to_map(
            points_to_3d(placed[keep]), self._map, se2_to_se3(start), 3.0 * sigma, sigma)))
        self._threshold.update(np.linalg.inv(se2_to_se3(start)) @ se2_to_se3(pose))
        fit = data_terms(placed[keep], np.zeros(len(keep)), MapIndex(self._map.point_cloud()[:, :2]), pose, twist,
                         sigma)
        return TurnEstimate(pose, twist, placed, len(keep), fit.n_matched, fit.residual_m, fit.information)

    def _accept(self, estimate: TurnEstimate, guess: PriorGuess, frame: RadarFrame, dt: float,
                per_turn: np.ndarray | None) -> None:
        """A believed turn: the motion model, the map and the next turn's prior image move on to it."""
        if dt > 0:
            self.velocity = se2_params(se2_inverse(self.pose) @ estimate.pose) / dt
            self.velocity_known = True
        if self._first is not None and dt > 0:  # the second turn: now the first can be placed
            first_points, first_times = self._first
            turns = dt / frame.settings.rotation_period_s
            twist = twist_between(self.pose, estimate.pose, turns) if frame.settings.intra_scan_motion else np.zeros(3)
            self._map.clear()
            self._insert(points_at_stamp(first_points, first_times, twist), self.pose)
            self._first = None
        self.pose, self.last_stamp_ns = estimate.pose, int(frame.stamp_ns)
        self._insert(estimate.points, estimate.pose)
        self.priors.keep(guess, per_turn, frame.settings)
        self.n_frames += 1

    def _insert(self, points: np.ndarray, pose: np.ndarray) -> None:
        spacing = float(self._settings.resolution_m)  # finer adds nothing to a map of radar pixels
        self._map.update(voxel_down_sample(points_to_3d(points), spacing), se2_to_se3(pose))

    def _bridge(self, index: int, stamp_ns: int, reason: str, timings: dict[str, float]) -> OdometryStep:
        """A turn not believed: the constant-velocity pose from the last good turn; nothing else changes."""
        pose = self.pose @ self._predicted(self._dt_s(stamp_ns))
        self.judge.bridge(index, stamp_ns, reason)
        self.n_frames += 1
        (log.debug if reason == "missing" else log.warning)(
            "turn %d (%d ns) bridged by the constant-velocity prediction: %s", index, stamp_ns, reason)
        return OdometryStep(index, int(stamp_ns), pose, np.zeros((0, 2)), None, reason, timings_ms=timings)

    # ------------------------------------------------------------------ checkpoints
    def __getstate__(self) -> dict:
        """Picklable state: the KISS-ICP voxel map as its points (rebuilt on loading)."""
        state = dict(self.__dict__)
        state["_registration"] = None
        if self._map is not None:
            state["_map"] = self._map.point_cloud().copy()
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._registration = self._new_registration()
        if state["_map"] is not None:
            points = state["_map"]
            self._map = VoxelHashMap(**self._map_params)
            if len(points):
                self._map.add_points(points)
