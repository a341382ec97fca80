"""``simulate``: a scenario config and a seed -> an in-memory sequence rendered lazily.

With ``sensor.intra_scan_motion`` (the default) each spoke of a frame is rendered from the ship's
pose at the moment the antenna sweeps it (``RadarSettings.spoke_time_turns``: the turn starts at the
bow and the frame's stamp names its start, middle or end), and vessels under way are placed where
they are at that moment too; the true pose of a frame is the pose at its stamp.

Every random stream comes from ``SeedSequence([session_salt, seed, ...])`` (the world from the
world seed alone), and every frame from its own stream, so a frame's bytes depend only on the
config, the seed and its index - not on which frames were rendered before.
"""

from __future__ import annotations

import logging
from collections import OrderedDict
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..geodesy import LocalFrame
from ..geometry import wrap_angle
from ..types import TIMING_FIELDS, TIMING_STATED, GpsTrack, RadarFrame, RadarSettings, Trajectory, frame_index
from .config import SimulationConfig
from .gps import simulate_gps
from .route import RouteStats, ShipMotion, default_frame_count, route_stats, simulate_motion
from .sensor import Footprints, RadarSensor, footprints
from .weather import Weather
from .world import Session, StaticWorld, Targets, WorldRaster, cached_raster, draw_session

log = logging.getLogger(__name__)

FRAME_CACHE = 4
MOTION_LEAD_S = 1.0
"""Span of the first velocity continued backwards to the spokes swept before the first frame's stamp."""


class SimulatedSequence:
    """A simulated sequence: satisfies ``xpress_slam.types.Sequence``; frames are rendered on access."""

    def __init__(self, config: SimulationConfig, seed: int, n_frames: int | None = None):
        self.config = config
        self.seed = int(seed)
        self.name = config.name
        root = np.random.SeedSequence([config.session_salt & 0xFFFFFFFF, self.seed & 0xFFFFFFFF, 7])
        s_motion, s_session, s_gps, s_speckle, self._frame_root = root.spawn(5)
        sensor = config.sensor
        self.period_s = 60.0 / sensor.rotation_rpm
        self.intra_scan_motion = bool(sensor.intra_scan_motion)
        n = n_frames or config.n_frames or default_frame_count(config.route, self.period_s)
        if n < 1:
            raise ConfigError("a simulation needs at least one frame")
        self.n_frames = int(n)
        self.duration_s = (self.n_frames - 1) * self.period_s
        period_ns = int(round(self.period_s * 1e9))
        t0 = config.route.start_stamp_ns
        self.stamps_ns = t0 + np.arange(self.n_frames, dtype=np.int64) * period_ns
        self.motion: ShipMotion = simulate_motion(config.route, self.duration_s + 5.0,
                                                  np.random.default_rng(s_motion))
        poses = self.motion.pose_at((self.stamps_ns - t0) * 1e-9)
        self.ground_truth = Trajectory(self.stamps_ns, poses[:, 0], poses[:, 1], poses[:, 2], frame="enu")
        self.geodetic_origin = (config.world.origin_lat_deg, config.world.origin_lon_deg)
        self.local_frame = LocalFrame(*self.geodetic_origin)
        self.gps: GpsTrack
        self.gps, self.gps_error_m = simulate_gps(config.gps, self.motion, t0, self.duration_s, self.local_frame,
                                                  np.random.default_rng(s_gps))
        region = visible_region(self.motion, self.duration_s, sensor.max_range_m, config.world.extent_m)
        self.static_world: StaticWorld
        self.raster: WorldRaster
        self.static_world, self.raster = cached_raster(config.world.model_dump_json(), region)
        self.session: Session = draw_session(config.world, config.clutter, self.static_world,
                                             np.random.default_rng(s_session), region)
        self.sensor = RadarSensor(sensor, config.clutter, config.route.antenna_height_m, s_speckle, config.weather)
        # its own stream, so that sequences without weather keep their bytes
        self.weather = Weather(config.weather, config.clutter,
                               np.random.SeedSequence([config.session_salt & 0xFFFFFFFF, self.seed & 0xFFFFFFFF, 17]))
        self.settings: RadarSettings = self.sensor.settings
        self._fixed = Targets.concat([self.static_world.static_targets, self.session.anchored])
        self._fixed_pts: Footprints = footprints(self._fixed, self.sensor.footprint_spacing_m)
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()
        self.stats: RouteStats = route_stats(self.ground_truth, self.motion.lap_length_m)
        self.metadata: dict[str, Any] = {
            "simulator": {
                "scenario": config.name, "seed": self.seed, "n_frames": self.n_frames,
                "route_length_m": round(self.stats.length_m, 1), "lap_length_m": round(self.motion.lap_length_m, 1),
                "laps": round(self.stats.laps, 2), "revisits": self.stats.revisits,
                "revisit_fraction": round(self.stats.revisit_fraction, 3), "world_seed": config.world.seed,
                "n_anchored_vessels": len(self.session.anchored), "n_moving_vessels": len(self.session.moving),
                "intra_scan_motion": self.intra_scan_motion, "n_spokes": sensor.n_azimuth,
                "rotation_direction": sensor.rotation_direction, "stamp_moment": sensor.stamp_moment,
            },
            "simulation_config": config.model_dump(mode="json"),
            TIMING_STATED: list(TIMING_FIELDS),
        }

    def __len__(self) -> int:
        return self.n_frames

    def __repr__(self) -> str:
        return f"SimulatedSequence(name={self.name!r}, seed={self.seed}, frames={self.n_frames})"

    def spoke_poses(self, index: int) -> np.ndarray:
        """(n_azimuth, 3) true x, y, yaw from which each spoke of frame ``index`` is swept (the ship's motion
        before the first frame continues its first velocity)."""
        t_s = (self.stamps_ns[index] - self.stamps_ns[0]) * 1e-9 + self.sensor.spoke_time_turns * self.period_s
        poses = self.motion.pose_at(np.maximum(t_s, 0.0))
        before = t_s < 0.0
        if before.any():
            rate = (self.motion.pose_at(MOTION_LEAD_S) - self.motion.pose_at(0.0))[0] / MOTION_LEAD_S
            rate[2] = wrap_angle(rate[2] * MOTION_LEAD_S) / MOTION_LEAD_S
            poses[before] += t_s[before, None] * rate[None, :]
        return poses

    def _moving_at(self, index: int, poses: np.ndarray | None = None) -> Targets:
        """Vessels under way at frame ``index``, each where it is when the antenna sweeps it (given the spoke
        ``poses``; else at the frame's stamp). Their elliptical tracks may cross land: hide them there."""
        t_frame = (self.stamps_ns[index] - self.stamps_ns[0]) * 1e-9
        moving = self.session.moving.at(t_frame)
        if poses is not None and len(moving):
            for _ in range(2):  # the spoke that sees each vessel, then the vessel at that spoke's time
                row, _ = self.sensor.spoke_of(moving.x_m, moving.y_m, poses)
                moving = self.session.moving.at(t_frame + self.sensor.spoke_time_turns[row] * self.period_s)
        afloat = self.raster.height_at(moving.x_m, moving.y_m) <= 0
        if afloat.all():
            return moving
        cols = ("x_m", "y_m", "length_m", "width_m", "heading_rad", "height_m", "reflectivity_db")
        return Targets(**{c: getattr(moving, c)[afloat] for c in cols},
                       kind=[k for k, a in zip(moving.kind, afloat) if a])

    def targets_at(self, index: int) -> Targets:
        """Every discrete target (static, anchored, moving) at frame ``index``."""
        return Targets.concat([self._fixed, self._moving_at(index)])

    def render(self, index: int, components: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """The Cartesian image of frame ``index`` (uint8, heading-up; shared with the cache: do not edit).

        ``components``: filled with the polar mean power of echoes and clutter (``RadarSensor.render_polar``).
        """
        if index in self._cache and components is None:
            self._cache.move_to_end(index)
            return self._cache[index]
        rng = np.random.default_rng(np.random.SeedSequence(self._frame_root.entropy,
                                                           spawn_key=self._frame_root.spawn_key + (index,)))
        pose = self.spoke_poses(index) if self.intra_scan_motion else self.ground_truth.params[index]
        moving = self._moving_at(index, pose if self.intra_scan_motion else None)
        targets = Targets.concat([self._fixed, moving])
        move_pts = footprints(moving, self.sensor.footprint_spacing_m)
        pts = Footprints(np.concatenate([self._fixed_pts.x_m, move_pts.x_m]),
                         np.concatenate([self._fixed_pts.y_m, move_pts.y_m]),
                         np.concatenate([self._fixed_pts.target, move_pts.target + len(self._fixed)]))
        # the weather of the turn at the frame's stamp (rain cells and wave crests drift slowly over one turn)
        t_frame = (self.stamps_ns[index] - self.stamps_ns[0]) * 1e-9
        weather = self.weather.at(t_frame) if self.weather.active else None
        image = self.sensor.render(pose, self.raster, targets, rng, pts=pts, rain=self.session.rain, weather=weather,
                                   components=components)
        self._cache[index] = image
        while len(self._cache) > FRAME_CACHE:
            self._cache.popitem(last=False)
        return image

    def __getitem__(self, index: int) -> RadarFrame:
        index = frame_index(index, len(self))
        # a copy: callers may edit their frame without touching the cache
        return RadarFrame(int(self.stamps_ns[index]), self.render(index).copy(), self.settings, index)


def simulate(config: SimulationConfig, seed: int = 0, n_frames: int | None = None) -> SimulatedSequence:
    """Simulate a scenario in memory; frames are rendered lazily (a few cached)."""
    return SimulatedSequence(config, seed, n_frames)


def visible_region(motion: ShipMotion, duration_s: float, max_range_m: float,
                   extent_m: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    """The part of the world (x0, y0, x1, y1, m, on a 100 m grid) the radar can see from the route."""
    r = max_range_m + 200.0
    xy = motion.pose_at(np.linspace(0.0, duration_s, 400))[:, :2]
    region = (max(float(xy[:, 0].min() - r), extent_m[0]), max(float(xy[:, 1].min() - r), extent_m[1]),
              min(float(xy[:, 0].max() + r), extent_m[2]), min(float(xy[:, 1].max() + r), extent_m[3]))
    return (float(np.floor(region[0] / 100.0) * 100.0), float(np.floor(region[1] / 100.0) * 100.0),
            float(np.ceil(region[2] / 100.0) * 100.0), float(np.ceil(region[3] / 100.0) * 100.0))
