"""The one polar <-> Cartesian conversion of radar images.

Polar images are (n_azimuth, n_range): row i is the bearing ``360 * i / n_azimuth`` degrees clockwise
from the bow, column j the range ``(j + 0.5) * max_range_m / n_range``. Cartesian images follow the
heading-up convention of ``xpress_slam.types``. Sampling maps are cached per geometry, so converting
a sequence costs one ``cv2.remap`` per frame. ``frame_polar`` is the step from a ``RadarFrame`` that
every stage takes (each with its own bins and range).
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:
    from ..types import RadarFrame


@lru_cache(maxsize=16)
def _cart_to_polar_maps(size_px: int, resolution_m: float, n_azimuth: int, n_range: int,
                        max_range_m: float) -> tuple[np.ndarray, np.ndarray]:
    c = (size_px - 1) / 2.0
    bearing = 2.0 * np.pi * np.arange(n_azimuth) / n_azimuth
    rng = (np.arange(n_range) + 0.5) * (max_range_m / n_range)
    rows = c - np.outer(np.cos(bearing), rng) / resolution_m
    cols = c + np.outer(np.sin(bearing), rng) / resolution_m
    return cols.astype(np.float32), rows.astype(np.float32)


@lru_cache(maxsize=16)
def _polar_to_cart_maps(size_px: int, resolution_m: float, n_azimuth: int, n_range: int,
                        max_range_m: float) -> tuple[np.ndarray, np.ndarray]:
    c = (size_px - 1) / 2.0
    idx = np.arange(size_px, dtype=float)
    fwd = (c - idx)[:, None] * resolution_m  # metres ahead, per row
    stbd = (idx - c)[None, :] * resolution_m  # metres to starboard, per column
    rng = np.hypot(fwd, stbd)
    bearing = np.arctan2(stbd, fwd) % (2.0 * np.pi)
    range_px = rng / (max_range_m / n_range) - 0.5
    az_px = bearing / (2.0 * np.pi) * n_azimuth
    return range_px.astype(np.float32), az_px.astype(np.float32)


def cartesian_to_polar(image: np.ndarray, resolution_m: float, n_azimuth: int = 720,
                       n_range: int | None = None, max_range_m: float | None = None,
                       interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
    """Resample a heading-up Cartesian image (own ship at the centre) to (n_azimuth, n_range).

    By default the range axis keeps the Cartesian resolution and reaches the image edge.
    """
    size = image.shape[0]
    if image.shape[0] != image.shape[1]:
        raise ValueError(f"radar images must be square, got {image.shape}")
    if max_range_m is None:
        max_range_m = (size / 2.0) * resolution_m
    if n_range is None:
        n_range = int(round(max_range_m / resolution_m))
    map_x, map_y = _cart_to_polar_maps(size, float(resolution_m), int(n_azimuth), int(n_range),
                                       float(max_range_m))
    return cv2.remap(image, map_x, map_y, interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def frame_polar(frame: RadarFrame, n_azimuth: int, n_range: int | None = None, max_range_m: float | None = None,
                mask_blind_zone: bool = False) -> tuple[np.ndarray, int]:
    """A radar frame as a uint8 polar image (n_azimuth, n_range) over [0, max_range_m] (default: up to
    the image edge, one range bin per pixel) and the index of its first unmasked range bin: with
    ``mask_blind_zone`` the bins inside the blind zone (``min_range_m``) are zeroed, else it is 0.

    The one step from a frame to polar of every stage (points, loop verification, the baselines); the
    frame's polarity is the reader's (``dataset.inverted``), so every stage sees echoes bright.
    """
    image = np.asarray(frame.image)
    if image.ndim != 2 or image.shape[0] != image.shape[1]:
        raise ValueError(f"radar frame {frame.index} must be a square single-channel image, got {image.shape}")
    if image.dtype != np.uint8:
        image = np.clip(image, 0, 255).astype(np.uint8)
    res = float(frame.settings.resolution_m)
    if max_range_m is None:
        max_range_m = image.shape[0] / 2.0 * res
    polar = cartesian_to_polar(image, res, n_azimuth=n_azimuth, n_range=n_range, max_range_m=max_range_m)
    first = 0
    if mask_blind_zone:
        bin_m = max_range_m / polar.shape[1]
        first = min(polar.shape[1], int(np.ceil(frame.settings.min_range_m / bin_m - 0.5)))
        polar[:, :first] = 0
    return polar, first


def frame_range_m(frame: RadarFrame) -> float:
    """How far a frame sees: the image's inscribed circle or the radar's maximum range, the nearer."""
    return min(frame.image.shape[0] / 2.0 * float(frame.settings.resolution_m), float(frame.settings.max_range_m))


def polar_to_cartesian(polar: np.ndarray, resolution_m: float, size_px: int, max_range_m: float,
                       interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
    """Resample a polar image (n_azimuth, n_range) over [0, max_range_m] to a heading-up square image."""
    n_azimuth, n_range = polar.shape[:2]
    map_x, map_y = _polar_to_cart_maps(int(size_px), float(resolution_m), n_azimuth, n_range,
                                       float(max_range_m))
    # wrap azimuth: pad one row from the start so bearings in [n-1, n) interpolate to row 0
    padded = np.concatenate([polar, polar[:1]], axis=0)
    return cv2.remap(padded, map_x, map_y, interpolation, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def range_mask(size_px: int, resolution_m: float, min_range_m: float, max_range_m: float) -> np.ndarray:
    """Boolean (size, size) mask of the pixels whose range lies in [min_range_m, max_range_m]."""
    return _range_mask(int(size_px), float(resolution_m), float(min_range_m), float(max_range_m))


@lru_cache(maxsize=16)
def _range_mask(size_px: int, resolution_m: float, min_range_m: float, max_range_m: float) -> np.ndarray:
    c = (size_px - 1) / 2.0
    idx = (np.arange(size_px) - c) * resolution_m
    r = np.hypot(idx[:, None], idx[None, :])
    mask = (r >= min_range_m) & (r <= max_range_m)
    mask.setflags(write=False)
    return mask
