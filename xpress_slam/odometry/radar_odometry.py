"""Scan-to-map radar odometry: radar points -> KISS-ICP (z = 0) seeded by a polar yaw prior -> SE(2).

One stateful class, ``RadarOdometry``, in the manner of ``kiss_icp.KissICP``: ``register_frame``
takes a radar frame and returns its world pose (the first frame defines the world, 'odom');
``odometry.pipeline.OdometryPipeline`` runs it over a sequence.

Why the derived defaults (MOANA Island: 3.25 m/px, 3.3 km, 24 rpm, a ship at ~12 kn moves ~15 m per
turn):

* the points are the leading edges of echoes (``radar.points``), not every echo pixel;
* the map voxel is 4 px (13 m), about the spacing of 0.35 deg azimuth bins at 2 km, so that a voxel
  holds a few points of one coastline and the neighbour search (3 x 3 voxels) covers the
  correspondence distance;
* the kernel sigma starts at 3 px and then follows KISS-ICP's adaptive threshold on the deviation
  from the prediction, floored at one pixel;
* every edge point is registered (KISS-ICP's 1.5-voxel source subsample would keep a few dozen);
* the initial guess takes its yaw from the circular cross-correlation of consecutive polar images,
  the previous one re-centred on the predicted position (a ship yaws several degrees between turns,
  which moves echoes at 2-3 km by tens of metres, beyond any threshold ICP could keep; without the
  re-centring a near coast abeam biases the yaw by degrees), and its translation from the mean of
  constant velocity and the phase correlation of the two frames (along a coast parallel to the track
  ICP corrects only part of a wrong guess, so the guess's error matters).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import cv2
import numpy as np
from kiss_icp.mapping import VoxelHashMap
from kiss_icp.pybind import kiss_icp_pybind
from kiss_icp.registration import Registration
from kiss_icp.voxelization import voxel_down_sample

from ..geometry import points_to_3d, se2, se2_inverse, se2_params, se2_to_se3, se3_to_se2
from ..radar.config import PointsConfig
from ..radar.points import points_from_polar, polar_image
from ..radar.polar import cartesian_to_polar
from ..radar.rotation import azimuth_spectrum, rotation_from_spectra
from ..types import RadarFrame, RadarSettings
from .config import OdometryConfig
from .deskew import deskew_image, deskew_points, motion_per_turn, se2_exp

log = logging.getLogger(__name__)

PRIOR_DESKEW_ROUNDS = 2
"""Yaw/translation priors on the image deskewed by the predicted motion, then by the motion they found."""

GATE_WARMUP_FRAMES = 5
"""The motion gate (``max_yaw_jump_deg``, ``max_translation_jump_m``) refuses nothing before this many frames
are registered: the first steps, without a motion model, may be far off, and a gate against their velocity
would refuse every correction after them."""

DESKEW_YAW_WINDOW_FRAMES = 1
"""A settling frame's rate of turn comes from its nearest neighbours only: a ship's rate of turn changes
within seconds (helm, waves), while its speed holds over the wider translation window."""


@dataclass
class OdometryStep:
    """The result of one frame."""

    index: int
    stamp_ns: int
    pose: np.ndarray
    """3x3 SE(2) world pose of the vessel (world = the first frame's pose)."""
    delta: np.ndarray
    """3x3 SE(2) motion since the previous frame (inv(previous pose) @ pose)."""
    points: np.ndarray
    """(N, 2) points of this frame in the vessel frame at its stamp (metres) as registered, deskewed by the
    constant-velocity motion when the odometry deskews; their final version comes from
    ``RadarOdometry.settled()``."""
    degenerate: bool
    """True when the frame had too few points, or its registration was refused (``max_yaw_jump_deg``,
    ``max_translation_jump_m``), and the pose is a prediction."""
    yaw_prior_rad: float
    """The polar cross-correlation yaw since the previous frame, NaN when not available or not trusted."""
    yaw_peak_ratio: float
    timings_ms: dict[str, float] = field(default_factory=dict)
    motion_per_turn: np.ndarray | None = None
    """3x3 SE(2) motion over one antenna turn by which the points were deskewed (None: not deskewed); the
    same motion deskews the frame's image (``odometry.deskew.deskew_image``)."""


@dataclass
class SettledFrame:
    """A frame whose points are final: those of a deskewed frame are moved once more, ``deskew_lag_frames``
    frames after its own, by the motion fitted over the frames around it (centred on its stamp rather than
    the motion before it, which lags half a turn behind a changing rate of turn)."""

    index: int
    """The frame's place in the sequence (0 = the first frame registered, missing frames counted)."""
    pose: np.ndarray
    """3x3 SE(2) world pose (as registered)."""
    points: np.ndarray | None
    """(N, 2) points in the vessel frame at the stamp: what the map holds and the loop closure gets; None for
    a missing frame."""
    motion_per_turn: np.ndarray | None
    """3x3 SE(2) motion over one turn the points were deskewed by (None: not deskewed)."""


@dataclass
class _Slot:
    """A registered (or missing) frame held until it settles."""

    index: int
    stamp_ns: int
    pose: np.ndarray
    measured: bool
    """The pose came from a registration (not a constant-velocity prediction)."""
    seen: np.ndarray | None
    time_turns: np.ndarray | None
    points: np.ndarray | None
    motion: np.ndarray | None
    period_s: float
    in_map: bool
    startup: bool = False
    """Went into the map as registered, before the map held ``deskew_lag_frames`` frames."""


class _RecordedThreshold:
    """KISS-ICP's adaptive threshold (a C++ object) that keeps the model deviations it was given, so
    that a checkpoint can rebuild it exactly by replaying them."""

    def __init__(self, **params: float):
        self.params = params
        self.deviations: list[np.ndarray] = []
        self._impl = kiss_icp_pybind._AdaptiveThreshold(**params)

    def _compute_threshold(self) -> float:
        return self._impl._compute_threshold()

    def _update_model_deviation(self, model_deviation: np.ndarray) -> None:
        self.deviations.append(np.array(model_deviation, float))
        self._impl._update_model_deviation(model_deviation=model_deviation)

    def __getstate__(self) -> dict:
        return {"params": self.params, "deviations": self.deviations}

    def __setstate__(self, state: dict) -> None:
        self.__init__(**state["params"])
        for deviation in state["deviations"]:
            self._update_model_deviation(deviation)


class RadarOdometry:
    """Stateful radar odometry; build it once per sequence from its config sections."""

    def __init__(self, config: OdometryConfig | None = None, points_config: PointsConfig | None = None):
        self.config = config or OdometryConfig()
        self.points_config = points_config or PointsConfig()
        self.pose = np.eye(3)
        self.velocity = np.zeros(3)
        """(vx, vy, vyaw) per second in the vessel frame (constant-velocity model)."""
        self.last_stamp_ns: int | None = None
        self.n_frames = 0
        self.n_degenerate = 0
        self.n_refused = 0
        """Frames whose registration jumped implausibly far from the prediction (counted as degenerate too)."""
        self._refused_in_row = 0
        self._n_registered = 0
        self.n_missing = 0
        self._last_small: np.ndarray | None = None
        self._last_small_deskewed = False
        self._history: list[_Slot] = []
        self._pending: list[_Slot] = []
        self._settled: list[SettledFrame] = []
        self._frames_in_map = 0
        self._n_startup = 0
        self._startup_settled: list[tuple[np.ndarray, np.ndarray | None]] = []
        self._velocity_known = False
        self._registration = Registration(self.config.max_num_iterations, self.config.convergence_criterion,
                                          self.config.max_threads)
        self._map: VoxelHashMap | None = None
        self._threshold = None
        self._settings: RadarSettings | None = None
        self._voxel_m = 0.0
        self._source_voxel_m = 0.0
        self._map_voxel_m = 0.0
        self._min_sigma_m = 0.0

    # ------------------------------------------------------------------ set-up from the first frame
    def _setup(self, settings: RadarSettings) -> None:
        c = self.config
        res = settings.resolution_m
        self._settings = settings
        self._voxel_m = float(c.voxel_size_m or 4.0 * res)
        self._source_voxel_m = float(c.source_voxel_m or res)
        self._map_voxel_m = float(c.map_point_spacing_m or res)
        max_dist = float(c.map_max_distance_m or settings.max_range_m)
        self._map = VoxelHashMap(self._voxel_m, max_dist, c.max_points_per_voxel)
        self._min_sigma_m = float(c.min_threshold_m or res)
        if c.fixed_threshold_m is None:
            self._threshold = _RecordedThreshold(
                initial_threshold=float(c.initial_threshold_m or 3.0 * res),
                min_motion_th=float(c.min_motion_m), max_range=float(settings.max_range_m))
        log.debug("odometry: voxel %.2f m, map radius %.0f m, min sigma %.2f m", self._voxel_m, max_dist,
                  self._min_sigma_m)

    # ------------------------------------------------------------------ checkpoints
    def __getstate__(self) -> dict:
        """Picklable state: the KISS-ICP voxel map as its points (rebuilt on loading, voxel by voxel in
        the same order), the registration as its config."""
        state = dict(self.__dict__)
        state["_registration"] = None
        if self._map is not None:
            m = self._map
            state["_map"] = {"points": m.point_cloud().copy(), "voxel_m": self._voxel_m,
                             "max_distance_m": float(self.config.map_max_distance_m or self._settings.max_range_m),
                             "max_points_per_voxel": self.config.max_points_per_voxel}
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        c = self.config
        self._registration = Registration(c.max_num_iterations, c.convergence_criterion, c.max_threads)
        if isinstance(state["_map"], dict):
            saved = state["_map"]
            self._map = VoxelHashMap(saved["voxel_m"], saved["max_distance_m"], saved["max_points_per_voxel"])
            if len(saved["points"]):
                self._map.add_points(saved["points"])

    @property
    def voxel_size_m(self) -> float:
        return self._voxel_m

    def _sigma(self) -> float:
        if self.config.fixed_threshold_m is not None:
            return float(self.config.fixed_threshold_m)
        return max(float(self._threshold._compute_threshold()), self._min_sigma_m)

    # ------------------------------------------------------------------ prediction
    def _predicted_delta(self, dt_s: float, yaw_rad: float | None = None) -> np.ndarray:
        v = self.velocity * dt_s
        return se2(v[0], v[1], v[2] if yaw_rad is None else yaw_rad)

    def _dt_s(self, stamp_ns: int) -> float:
        return 0.0 if self.last_stamp_ns is None else (int(stamp_ns) - self.last_stamp_ns) * 1e-9

    def _accept(self, new_pose: np.ndarray, stamp_ns: int, dt_s: float, registered: bool) -> np.ndarray:
        delta = se2_inverse(self.pose) @ new_pose
        if dt_s > 0:
            self.velocity = se2_params(delta) / dt_s
            self._velocity_known = registered
        self.pose = new_pose
        self.last_stamp_ns = int(stamp_ns)
        return delta

    # ------------------------------------------------------------------ public API
    def register_missing(self, stamp_ns: int) -> np.ndarray:
        """A frame that could not be read: its constant-velocity pose from the last good frame.

        The state stays that of the last good frame (pose, stamp, velocity, the image of the yaw prior),
        so the next good frame is registered across the whole gap: its prediction and its yaw prior span
        the gap's time step, and N missing frames cost what N steps of constant-velocity prediction cost.
        """
        new_pose = self.pose @ self._predicted_delta(self._dt_s(stamp_ns))
        self.n_missing += 1
        if self._map is not None:
            self._hold(_Slot(self.n_frames, int(stamp_ns), new_pose.copy(), False, None, None, None, None, 1.0,
                             in_map=True))
        else:  # nothing registered yet: nothing to wait for
            self._settled.append(SettledFrame(self.n_frames, new_pose.copy(), None, None))
        self.n_frames += 1
        log.debug("frame at %d ns missing: constant-velocity prediction", int(stamp_ns))
        return new_pose

    def register_frame(self, frame: RadarFrame) -> OdometryStep:
        """Register one radar frame; returns its world pose and the points it used.

        When the frame is deskewed its final points come later, from ``settled()`` (see ``SettledFrame``).
        """
        t0 = time.perf_counter()
        if self._map is None:
            self._setup(frame.settings)
        polar, geo = polar_image(frame, self.points_config)
        seen, bearing = points_from_polar(polar, geo, self.points_config, return_bearing=True)
        deskew = self._deskews(frame.settings) and len(seen) > 0
        time_turns = frame.settings.spoke_time_turns(bearing) if deskew else None
        t1 = time.perf_counter()
        dt = self._dt_s(frame.stamp_ns)
        small, small_deskewed, yaw_prior, peak, translation_guess = self._frame_priors(frame, dt)
        t2 = time.perf_counter()
        first = self.n_frames == 0 or self._map.empty()
        guess_delta = self._guess_delta(dt, yaw_prior, translation_guess)
        degenerate = len(seen) < self.config.min_points
        sigma = self._sigma()
        refused = False
        if degenerate:
            log.warning("frame %d (%d ns): %d points < %d, constant-velocity prediction", frame.index,
                        frame.stamp_ns, len(seen), self.config.min_points)
            new_pose = self.pose @ guess_delta if not first else self.pose.copy()
            points, per_turn_used = seen, None
            self.n_degenerate += 1
        else:
            new_pose, points, per_turn_used = self._register(seen, time_turns, guess_delta, dt, first, sigma,
                                                             frame.settings.rotation_period_s)
            predicted = self.pose @ self._predicted_delta(dt)
            if not first and self._refuses(se2_inverse(predicted) @ new_pose):
                # the initial guess (the priors' yaw) when it is plausible itself, else constant velocity
                guess = self.pose @ guess_delta
                new_pose = predicted if self._refuses(se2_inverse(predicted) @ guess, count=False) else guess
                kept = "constant-velocity prediction" if new_pose is predicted else "priors' guess"
                log.warning("frame %d (%d ns): registration far from the prediction, kept the %s", frame.index,
                            frame.stamp_ns, kept)
                per_turn_used = None
                degenerate = refused = True
                self.n_degenerate += 1
        # a refused frame keeps the velocity it was predicted with (the last registered one) as known
        delta = self._accept(new_pose, frame.stamp_ns, dt, registered=(refused or not degenerate) and not first)
        self._n_registered += int(not degenerate and not first)
        if refused:  # its image is not trusted either: the next frame's priors start afresh
            self._last_small = None
        else:
            self._keep_prior_image(small, small_deskewed, delta, dt, frame.settings)
        self._hold(_Slot(self.n_frames, int(frame.stamp_ns), new_pose.copy(), not degenerate, seen, time_turns,
                         points, per_turn_used, frame.settings.rotation_period_s, in_map=degenerate))
        self.n_frames += 1
        t4 = time.perf_counter()
        timings = {"points": (t1 - t0) * 1e3, "rotation": (t2 - t1) * 1e3, "icp": (t4 - t2) * 1e3,
                   "total": (t4 - t0) * 1e3}
        return OdometryStep(index=frame.index, stamp_ns=int(frame.stamp_ns), pose=new_pose.copy(), delta=delta,
                            points=points, degenerate=degenerate, yaw_prior_rad=yaw_prior, yaw_peak_ratio=peak,
                            timings_ms=timings, motion_per_turn=per_turn_used)

    def _frame_priors(self, frame: RadarFrame, dt: float):
        """(downsampled image, it deskewed or None, yaw prior, its peak ratio, phase-correlation translation)."""
        yaw_prior, peak, translation_guess = float("nan"), 0.0, None
        small = small_deskewed = None
        if not self.config.rotation_prior:
            return small, small_deskewed, yaw_prior, peak, translation_guess
        small = self._prior_image(frame)
        prev = self._last_small
        if prev is None or prev.shape != small.shape:
            return small, small_deskewed, yaw_prior, peak, translation_guess
        if self._deskews_prior(frame.settings) and self._velocity_known and self._last_small_deskewed:
            # each image deskewed by its own motion (the previous one by its registered motion): this one by
            # the constant-velocity prediction, then by the motion the priors found (without a motion model
            # both stay as they are: a wrong deskew would bias the translation prior)
            motion = self._predicted_delta(dt)
            for _ in range(PRIOR_DESKEW_ROUNDS):
                per_turn = motion_per_turn(motion, dt, frame.settings.rotation_period_s)
                small_deskewed = deskew_image(small, frame.settings, per_turn)
                yaw_prior, peak, translation_guess = self._priors(prev, small_deskewed, dt, frame.settings)
                motion = self._guess_delta(dt, yaw_prior, translation_guess)
        else:
            yaw_prior, peak, translation_guess = self._priors(prev, small, dt, frame.settings)
        return small, small_deskewed, yaw_prior, peak, translation_guess

    def _register(self, seen: np.ndarray, time_turns: np.ndarray | None, guess_delta: np.ndarray, dt: float,
                  first: bool, sigma: float, period_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """ICP of the frame's points (deskewed by the motion under constant velocity: predicted, then as
        registered) against the map: (pose, the points registered, the motion per turn they were deskewed by)."""
        points, per_turn_used = seen, None
        if first:  # no motion model yet: the velocity is that of the previous frames, if any
            if time_turns is not None:
                per_turn_used = motion_per_turn(guess_delta, dt, period_s)
                points = deskew_points(seen, time_turns, per_turn_used)
            return self.pose.copy(), points, per_turn_used
        initial_guess = self.pose @ guess_delta
        new_pose = initial_guess
        for _ in range(self.config.deskew_iterations if time_turns is not None else 1):
            if time_turns is not None:
                per_turn_used = motion_per_turn(se2_inverse(self.pose) @ new_pose, dt, period_s)
                points = deskew_points(seen, time_turns, per_turn_used)
            source = voxel_down_sample(points_to_3d(points), self._source_voxel_m)
            pose4 = self._registration.align_points_to_map(source, self._map, se2_to_se3(new_pose),
                                                           3.0 * sigma, sigma)
            new_pose = se3_to_se2(np.asarray(pose4))
        if self._threshold is not None and not self._refuses(se2_inverse(self.pose @ self._predicted_delta(dt))
                                                             @ new_pose, count=False):
            deviation = np.linalg.inv(se2_to_se3(initial_guess)) @ se2_to_se3(new_pose)
            self._threshold._update_model_deviation(model_deviation=deviation)
        return new_pose, points, per_turn_used

    def _refuses(self, jump: np.ndarray, count: bool = True) -> bool:
        """Whether a registration ``jump`` (SE(2): the registered pose against the constant-velocity prediction)
        is beyond ``max_yaw_jump_deg`` / ``max_translation_jump_m``; ``count`` keeps the tally of refusals in a
        row (after ``max_refused_frames`` of them the next one is accepted)."""
        c = self.config
        if (not self._velocity_known or self._n_registered < GATE_WARMUP_FRAMES
                or (c.max_yaw_jump_deg is None and c.max_translation_jump_m is None)):
            return False
        x, y, yaw = se2_params(jump)
        far = ((c.max_yaw_jump_deg is not None and abs(np.rad2deg(yaw)) > c.max_yaw_jump_deg)
               or (c.max_translation_jump_m is not None and np.hypot(x, y) > c.max_translation_jump_m))
        refuse = far and self._refused_in_row < c.max_refused_frames
        if count:
            self._refused_in_row = self._refused_in_row + 1 if refuse else 0
            self.n_refused += int(refuse)
        return refuse

    def _keep_prior_image(self, small: np.ndarray | None, small_deskewed: np.ndarray | None, delta: np.ndarray,
                          dt: float, settings: RadarSettings) -> None:
        """Keep the downsampled image for the next prior, deskewed (by the last prior round's motion if there
        was one, else by the motion just registered)."""
        if small is None:
            return
        self._last_small_deskewed = self._deskews_prior(settings) and dt > 0
        if small_deskewed is not None:
            small = small_deskewed
        elif self._last_small_deskewed:
            small = deskew_image(small, settings, motion_per_turn(delta, dt, settings.rotation_period_s))
        self._last_small = small

    # ------------------------------------------------------------------ settling: the final deskew
    def _lag(self) -> int:
        deskews = self._settings is not None and self._deskews(self._settings)
        return self.config.deskew_lag_frames if deskews else 0

    def _hold(self, slot: _Slot) -> None:
        """Keep a frame until ``deskew_lag_frames`` frames after it are registered, then settle it. While the
        map holds fewer frames than the lag a frame goes into the map at once (the next needs a map)."""
        self._history.append(slot)
        del self._history[:-(2 * self.config.deskew_lag_frames + 2)]
        if not slot.in_map and (self._lag() == 0 or self._frames_in_map < self._lag()):
            self._insert(slot, slot.points)
            slot.startup = self._lag() > 0
            self._n_startup += int(slot.startup)
        self._pending.append(slot)
        while self._pending and self._pending[0].index <= slot.index - self._lag():
            self._settle(self._pending.pop(0))

    def _rebuild_startup(self, slot: _Slot, points: np.ndarray | None) -> None:
        """The first frames went into the map as registered (the next frame needs a map): once they have all
        settled the map is built again from their final points."""
        self._startup_settled.append((slot.pose.copy(), points))
        if len(self._startup_settled) < self._n_startup:
            return
        self._map.clear()
        for pose, final in self._startup_settled:
            if final is not None and len(final):
                self._map.update(voxel_down_sample(points_to_3d(final), self._map_voxel_m), se2_to_se3(pose))
        self._startup_settled = []

    def _insert(self, slot: _Slot, points: np.ndarray) -> None:
        self._map.update(voxel_down_sample(points_to_3d(points), self._map_voxel_m), se2_to_se3(slot.pose))
        slot.in_map = True
        self._frames_in_map += 1

    def _settle(self, slot: _Slot) -> None:
        points, motion = slot.points, slot.motion
        if slot.time_turns is not None and self._lag() > 0 and slot.measured:
            fitted = self._fitted_motion(slot)
            if fitted is not None:
                motion = fitted
                points = deskew_points(slot.seen, slot.time_turns, motion)
        if not slot.in_map and points is not None:
            self._insert(slot, points)
        elif slot.startup:
            self._rebuild_startup(slot, points)
        self._settled.append(SettledFrame(slot.index, slot.pose.copy(), points, motion))
        slot.seen = slot.time_turns = slot.points = None  # only the pose is needed from now on

    def _fitted_motion(self, slot: _Slot) -> np.ndarray | None:
        """The motion over one turn of a held frame, centred on its stamp: the slope through its pose of the
        poses of the frames around it (translation: ``deskew_lag_frames`` each side, rate of turn: the nearest
        one each side), in its vessel frame. None when no registered neighbour is near enough."""
        inv = se2_inverse(slot.pose)
        num, den = np.zeros(3), np.zeros(3)
        for other in self._history:
            gap = abs(other.index - slot.index)
            if other is slot or not other.measured or gap > self.config.deskew_lag_frames:
                continue
            tau = (other.stamp_ns - slot.stamp_ns) * 1e-9 / slot.period_s
            use = np.array([1.0, 1.0, float(gap <= DESKEW_YAW_WINDOW_FRAMES)])
            num += use * tau * se2_params(inv @ other.pose)
            den += use * tau * tau
        if np.any(den <= 0):
            return None
        return se2_exp(num / den)

    def settled(self) -> list[SettledFrame]:
        """The frames settled since the last call, in order: their final points and the motion they were
        deskewed by (``deskew_lag_frames`` frames after their own registration; at once without deskew)."""
        out, self._settled = self._settled, []
        return out

    def flush(self) -> list[SettledFrame]:
        """Settle every held frame (the end of a sequence) with the neighbours there are, and return the rest."""
        while self._pending:
            self._settle(self._pending.pop(0))
        return self.settled()

    def _deskews(self, settings: RadarSettings) -> bool:
        """Whether this frame's points (and prior images) are deskewed."""
        return self.config.deskew and settings.intra_scan_motion

    def _deskews_prior(self, settings: RadarSettings) -> bool:
        return self.config.deskew_prior and self._deskews(settings)

    def _priors(self, prev_small: np.ndarray, small: np.ndarray, dt: float,
                settings: RadarSettings) -> tuple[float, float, np.ndarray | None]:
        """(yaw prior or NaN when not trusted, its peak ratio, phase-correlation translation or None) between
        the previous and the current downsampled frame."""
        translation_guess = None
        t_pred = self.velocity[:2] * dt
        spec = azimuth_spectrum(self._polar_for_prior(small, settings))
        est = self._yaw_prior(prev_small, spec, t_pred, settings)
        if not self._velocity_known or self.config.translation_prior != "constant_velocity":
            # alternate translation (phase correlation) and yaw; always when there is no motion model
            for _ in range(self.config.prior_iterations if self._velocity_known else 3):
                t_pc = self._translation_prior(prev_small, small, est.yaw_rad, settings)
                if t_pc is None:
                    break
                translation_guess = t_pc
                est = self._yaw_prior(prev_small, spec, t_pc, settings)
        yaw_prior = est.yaw_rad if est.peak_ratio >= self.config.rotation_min_peak_ratio else float("nan")
        return yaw_prior, est.peak_ratio, translation_guess

    def _guess_delta(self, dt: float, yaw_prior: float, translation_guess: np.ndarray | None) -> np.ndarray:
        """The initial guess of the motion since the previous frame: constant velocity, its yaw from the prior
        and its translation blended with (or replaced by) the phase correlation's."""
        guess_delta = self._predicted_delta(dt, None if np.isnan(yaw_prior) else yaw_prior)
        if translation_guess is not None:
            if self._velocity_known and self.config.translation_prior == "blend":
                # the two guesses err independently: constant velocity inherits the previous step's
                # error, phase correlation has its own (ICP corrects only part of it along a coast)
                translation_guess = 0.5 * (translation_guess + guess_delta[:2, 2])
            guess_delta[:2, 2] = translation_guess
        return guess_delta

    def _prior_image(self, frame: RadarFrame) -> np.ndarray:
        """The frame at 1/``rotation_downsample`` resolution (area average), kept for the next yaw prior."""
        k = self.config.rotation_downsample
        image = frame.image
        if k <= 1:
            return image
        size = image.shape[0] // k
        return cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA)

    def _polar_for_prior(self, small: np.ndarray, settings: RadarSettings) -> np.ndarray:
        """Polar image of a downsampled frame: blind zone zeroed, columns weighted by range (far echoes
        pin the yaw best: a translation error moves them least in bearing)."""
        res = settings.resolution_m * (settings.image_size_px / small.shape[0])
        max_range = float(self.points_config.max_range_m or settings.max_range_m)
        n_range = max(8, int(max_range / res))
        polar = cartesian_to_polar(small, res, n_azimuth=self.points_config.n_azimuth, n_range=n_range,
                                   max_range_m=n_range * res).astype(np.float32)
        rng = (np.arange(n_range) + 0.5) * res
        min_range = float(self.points_config.min_range_m if self.points_config.min_range_m is not None
                          else settings.min_range_m)
        weight = np.where(rng < min_range, 0.0, rng / max_range if self.config.rotation_range_weighting else 1.0)
        return polar * weight[None, :].astype(np.float32)

    def _yaw_prior(self, prev_small: np.ndarray, spectrum: np.ndarray, t_pred_m: np.ndarray,
                   settings: RadarSettings):
        """Yaw since the previous frame: its image re-centred on the predicted position, then the circular
        cross-correlation of the two polar images (``radar.rotation``). Without the re-centring a near
        coast abeam shifts in bearing by (step / range) rad and biases the yaw by degrees."""
        res = settings.resolution_m * (settings.image_size_px / prev_small.shape[0])
        tx, ty = float(t_pred_m[0]) / res, float(t_pred_m[1]) / res
        if abs(tx) > 1e-3 or abs(ty) > 1e-3:
            m = np.array([[1.0, 0.0, -ty], [0.0, 1.0, -tx]])
            prev_small = cv2.warpAffine(prev_small, m, prev_small.shape[::-1], flags=cv2.INTER_LINEAR |
                                        cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        a = azimuth_spectrum(self._polar_for_prior(prev_small, settings))
        return rotation_from_spectra(a, spectrum, self.points_config.n_azimuth)

    def _translation_prior(self, prev_small: np.ndarray, small: np.ndarray, yaw_rad: float,
                           settings: RadarSettings) -> np.ndarray | None:
        """Translation since the previous frame (its vessel frame, metres) by phase correlation of the
        previous image with the current one turned back by ``yaw_rad``; None when the peak is weak.
        Used only while no motion model exists (first step, after a missing or degenerate frame)."""
        res = settings.resolution_m * (settings.image_size_px / small.shape[0])
        c = (small.shape[0] - 1) / 2.0
        turned = cv2.warpAffine(small, cv2.getRotationMatrix2D((c, c), float(np.rad2deg(yaw_rad)), 1.0),
                                small.shape[::-1], flags=cv2.INTER_LINEAR)
        window = cv2.createHanningWindow(small.shape[::-1], cv2.CV_32F)
        (shift_cols, shift_rows), response = cv2.phaseCorrelate(prev_small.astype(np.float32),
                                                                turned.astype(np.float32), window)
        if response < self.config.translation_min_response:
            return None
        return np.array([shift_rows * res, shift_cols * res])
