"""The own ship's motion: a smooth closed route sailed lap after lap, with speed changes,
slow drift off the planned track and smooth yaw jitter from waves and helm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import cKDTree

from ..geometry import wrap_angle
from ..types import Trajectory
from .config import RouteConfig

MOTION_DT_S = 0.25
"""Time step of the simulated motion; frames and GPS fixes are interpolated from it."""


def smooth_noise(rng: np.random.Generator, n: int, scale_samples: float) -> np.ndarray:
    """Gaussian-filtered white noise with unit std and a correlation of ``scale_samples``."""
    sigma = max(float(scale_samples), 1e-3)
    pad = int(4 * sigma) + 1
    white = rng.standard_normal(n + 2 * pad)
    out = gaussian_filter1d(white, sigma, mode="reflect")[pad:pad + n]
    return out * np.sqrt(2.0 * np.sqrt(np.pi) * sigma) if sigma >= 0.5 else out


def lap_curve(cfg: RouteConfig, step_m: float = 2.0) -> np.ndarray:
    """The planned closed lap through the waypoints, corners rounded, resampled every ``step_m``.

    The last point is not repeated: the lap closes from the last point back to the first.
    """
    wp = np.asarray(cfg.waypoints_m, float)
    if len(wp) < 2:
        raise ValueError("a route needs at least two waypoints")
    closed = np.concatenate([wp, wp[:1]])
    seg = np.hypot(*np.diff(closed, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    dense_s = np.arange(0.0, s[-1], step_m)
    pts = np.stack([np.interp(dense_s, s, closed[:, 0]), np.interp(dense_s, s, closed[:, 1])], axis=-1)
    if cfg.corner_radius_m > 0:
        pts = gaussian_filter1d(pts, cfg.corner_radius_m / step_m / 1.5, axis=0, mode="wrap")
    # uniform arc length after smoothing
    closed = np.concatenate([pts, pts[:1]])
    seg = np.hypot(*np.diff(closed, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    u = np.arange(0.0, s[-1], step_m)
    return np.stack([np.interp(u, s, closed[:, 0]), np.interp(u, s, closed[:, 1])], axis=-1)


def lap_length_m(cfg: RouteConfig) -> float:
    lap = lap_curve(cfg)
    return float(np.hypot(*np.diff(np.concatenate([lap, lap[:1]]), axis=0).T).sum())


def default_frame_count(cfg: RouteConfig, period_s: float) -> int:
    """Frames for sailing all laps at the mean speed, and 3 % more so that the route closes."""
    return int(1.03 * cfg.repeat * lap_length_m(cfg) / (cfg.speed_mps * period_s)) + 1


@dataclass
class ShipMotion:
    """True planar motion on a fine time grid (seconds since the first frame)."""

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    yaw_unwrapped: np.ndarray
    speed_mps: np.ndarray
    lap_length_m: float

    def pose_at(self, t_s: np.ndarray) -> np.ndarray:
        """(N, 3) x, y, yaw at times in seconds (linear interpolation)."""
        t = np.atleast_1d(np.asarray(t_s, float))
        return np.stack([np.interp(t, self.t_s, self.x_m), np.interp(t, self.t_s, self.y_m),
                         wrap_angle(np.interp(t, self.t_s, self.yaw_unwrapped))], axis=-1)


def simulate_motion(cfg: RouteConfig, duration_s: float, rng: np.random.Generator) -> ShipMotion:
    """Sail the laps for ``duration_s`` (going round again if the frames outlast the route)."""
    lap = lap_curve(cfg)
    closed = np.concatenate([lap, lap[:1]])
    seg = np.hypot(*np.diff(closed, axis=0).T)
    s_lap = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(s_lap[-1])
    tangent = np.gradient(closed, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True) + 1e-12
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=-1)

    n = int(np.ceil(duration_s / MOTION_DT_S)) + 2
    t = np.arange(n) * MOTION_DT_S
    speed = cfg.speed_mps + cfg.speed_variation_mps * smooth_noise(rng, n, 60.0 / MOTION_DT_S)
    speed = np.clip(speed, 3.0, 8.0)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * MOTION_DT_S)])
    # slow drift across the planned track, as a function of the distance sailed (laps differ)
    ds = 10.0
    s_grid = np.arange(0.0, s[-1] + 2 * ds, ds)
    drift = cfg.cross_track_sigma_m * smooth_noise(rng, len(s_grid), cfg.cross_track_scale_m / ds)
    offset = np.interp(s, s_grid, drift)
    sm = s % length
    px = np.interp(sm, s_lap, closed[:, 0]) + offset * np.interp(sm, s_lap, normal[:, 0])
    py = np.interp(sm, s_lap, closed[:, 1]) + offset * np.interp(sm, s_lap, normal[:, 1])
    # heading along the sailed path, plus smooth jitter from waves and helm
    course = np.unwrap(np.arctan2(np.gradient(py), np.gradient(px)))
    jitter = np.deg2rad(cfg.yaw_jitter_deg) * smooth_noise(rng, n, cfg.yaw_jitter_tau_s / MOTION_DT_S / 2.0)
    return ShipMotion(t, px, py, course + jitter, speed, length)


@dataclass
class RouteStats:
    """How much a trajectory revisits itself."""

    length_m: float
    laps: float
    revisits: int
    """Stretches of frames within ``radius_m`` of where the ship was at least ``min_gap_s`` earlier."""
    revisit_fraction: float


def route_stats(trajectory: Trajectory, lap_length_m: float | None = None, radius_m: float = 50.0,
                min_gap_s: float = 120.0) -> RouteStats:
    """Path length, laps and revisit stretches of a true trajectory."""
    xy, t = trajectory.xy, trajectory.stamps_ns * 1e-9
    length = float(trajectory.path_length_m()[-1]) if len(trajectory) else 0.0
    revisit = np.zeros(len(xy), bool)
    if len(xy) > 1:
        tree = cKDTree(xy)
        for i, nb in enumerate(tree.query_ball_point(xy, radius_m)):
            nb = np.asarray(nb, int)
            revisit[i] = bool(np.any(t[i] - t[nb] >= min_gap_s))
    # stretches of revisit frames, bridging gaps of up to 3 frames
    idx = np.flatnonzero(revisit)
    stretches = int(len(idx) > 0) + int(np.sum(np.diff(idx) > 4)) if len(idx) else 0
    laps = length / lap_length_m if lap_length_m else float("nan")
    return RouteStats(length, laps, stretches, float(revisit.mean()) if len(revisit) else 0.0)
