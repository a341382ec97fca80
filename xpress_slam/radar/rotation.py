"""Relative yaw between two radar frames from the circular cross-correlation of their polar images.

With heading-up images a static echo at bearing b (clockwise from the bow) moves to bearing b + dyaw
when the ship yaws by dyaw counter-clockwise (to port). Correlating the two polar images along
azimuth (summed over range, by FFT) finds that shift for the whole frame at once; the same estimate
seeds the odometry's registration and the loop verification's ICP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RotationEstimate:
    yaw_rad: float
    """Yaw of frame b relative to frame a (counter-clockwise positive), in (-pi, pi]."""
    peak_ratio: float
    """Correlation peak over the mean of the correlation away from it: > 1, larger is more certain."""
    correlation: np.ndarray
    """Normalised correlation per azimuth shift (for plots and yaw hypotheses)."""


def azimuth_spectrum(polar: np.ndarray) -> np.ndarray:
    """FFT along azimuth of a polar image (n_azimuth, n_range) with each range column mean-removed.

    Computing it once per frame lets ``rotation_from_spectra`` correlate a frame with many others.
    """
    p = np.asarray(polar, np.float32)
    p = p - p.mean(axis=0, keepdims=True)
    return np.fft.rfft(p, axis=0)


def rotation_from_spectra(spec_a: np.ndarray, spec_b: np.ndarray, n_azimuth: int) -> RotationEstimate:
    """Yaw of b relative to a from two ``azimuth_spectrum`` results of the same shape."""
    cross = np.sum(np.conj(spec_a) * spec_b, axis=1)
    corr = np.fft.irfft(cross, n=n_azimuth)
    scale = np.sqrt(np.sum(np.abs(spec_a) ** 2) * np.sum(np.abs(spec_b) ** 2)) + 1e-12
    corr = corr * (n_azimuth / scale)
    k = int(np.argmax(corr))
    # parabolic interpolation of the peak for sub-bin accuracy
    y0, y1, y2 = corr[(k - 1) % n_azimuth], corr[k], corr[(k + 1) % n_azimuth]
    denom = y0 - 2.0 * y1 + y2
    delta = 0.5 * (y0 - y2) / denom if abs(denom) > 1e-12 else 0.0
    shift = (k + float(np.clip(delta, -0.5, 0.5)))
    if shift > n_azimuth / 2.0:
        shift -= n_azimuth
    away = np.ones(n_azimuth, bool)
    width = max(1, n_azimuth // 72)
    away[[(k + d) % n_azimuth for d in range(-width, width + 1)]] = False
    rest = np.abs(corr[away]).mean() if away.any() else 1.0
    return RotationEstimate(float(shift * 2.0 * np.pi / n_azimuth), float(y1 / (rest + 1e-12)), corr)


def estimate_rotation(polar_a: np.ndarray, polar_b: np.ndarray) -> RotationEstimate:
    """Yaw of frame b relative to frame a from their polar images (same shape)."""
    if polar_a.shape != polar_b.shape:
        raise ValueError(f"polar images differ in shape: {polar_a.shape} vs {polar_b.shape}")
    return rotation_from_spectra(azimuth_spectrum(polar_a), azimuth_spectrum(polar_b), polar_a.shape[0])
