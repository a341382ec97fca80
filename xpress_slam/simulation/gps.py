"""Simulated GNSS fixes: the true position plus a slow correlated error and white noise,
with optional dropouts, turned into latitude/longitude by the one ``LocalFrame``.
"""

from __future__ import annotations

import numpy as np

from ..geodesy import LocalFrame
from ..types import GpsTrack
from .config import GpsConfig
from .route import ShipMotion


def simulate_gps(cfg: GpsConfig, motion: ShipMotion, start_stamp_ns: int, duration_s: float, frame: LocalFrame,
                 rng: np.random.Generator) -> tuple[GpsTrack, np.ndarray]:
    """GPS fixes over ``[0, duration_s]``; returns the track and the (N, 2) ENU errors it carries."""
    dt = 1.0 / cfg.rate_hz
    t = np.arange(0.0, duration_s + 1e-9, dt)
    truth = motion.pose_at(t)[:, :2]
    # first-order Gauss-Markov error (stationary from the start), plus white noise
    a = np.exp(-dt / cfg.walk_tau_s)
    drive = rng.standard_normal((len(t), 2)) * cfg.walk_sigma_m * np.sqrt(1.0 - a * a)
    walk = np.empty((len(t), 2))
    walk[0] = rng.standard_normal(2) * cfg.walk_sigma_m
    for i in range(1, len(t)):
        walk[i] = a * walk[i - 1] + drive[i]
    err = walk + rng.standard_normal((len(t), 2)) * cfg.white_sigma_m
    keep = np.ones(len(t), bool)
    n_drop = rng.poisson(cfg.dropouts_per_hour * duration_s / 3600.0) if cfg.dropouts_per_hour > 0 else 0
    for _ in range(n_drop):
        t0 = rng.uniform(0.0, duration_s)
        keep &= ~((t >= t0) & (t < t0 + rng.uniform(*cfg.dropout_duration_s)))
    meas = truth + err
    lat, lon = frame.to_geodetic(meas[keep, 0], meas[keep, 1])
    var_h = cfg.white_sigma_m ** 2 + cfg.walk_sigma_m ** 2
    cov = np.zeros((int(keep.sum()), 3, 3))
    cov[:, 0, 0] = cov[:, 1, 1] = var_h
    cov[:, 2, 2] = 4.0 * var_h
    stamps = start_stamp_ns + np.rint(t[keep] * 1e9).astype(np.int64)
    return GpsTrack(stamps, lat, lon, np.zeros(int(keep.sum())), cov), err[keep]
