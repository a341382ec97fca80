"""Range-adaptive sea-clutter thresholds (pure functions, no I/O).

Sea clutter fills most bearings at a given range - strongest round the own ship, falling with range -
while land and targets fill only a few. Robust statistics over azimuth therefore measure the clutter
level of each range and leave the targets above it; it is the software counterpart of a radar's
sensitivity time control (STC). Point extraction (``radar.points``) and the XPRESS binarisation
(``place_recognition.xpress``) both threshold with this one level.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from .polar import cartesian_to_polar

CLUTTER_AZIMUTHS = 128
"""Azimuth samples of a Cartesian image the clutter statistics are taken over."""
CLUTTER_RANGE_PX = 4
"""Range bin (pixels) of a Cartesian image's clutter level; the level is smoothed over 3 bins."""


def range_clutter_level(polar: np.ndarray, k: float, floor: float, azimuth_step: int = 8,
                        smooth_bins: int = 9) -> np.ndarray:
    """Per range bin of a polar image: max(floor, median + k x (75th percentile - median)) over azimuth.

    The statistics use every ``azimuth_step``-th azimuth row and are smoothed over ``smooth_bins``
    range bins. Returns (n_range,) float32.
    """
    sample = np.asarray(polar)[::max(int(azimuth_step), 1)]
    q50, q75 = np.percentile(sample, [50.0, 75.0], axis=0)
    level = q50 + float(k) * (q75 - q50)
    if smooth_bins > 1:
        half = int(smooth_bins) // 2
        level = np.convolve(np.pad(level, half, mode="edge"), np.ones(2 * half + 1) / (2 * half + 1), mode="valid")
    return np.maximum(level, float(floor)).astype(np.float32)


@lru_cache(maxsize=4)
def _range_bin(size_px: int) -> np.ndarray:
    """Per pixel: the clutter range bin (CLUTTER_RANGE_PX wide) its distance from the centre falls in."""
    c = (size_px - 1) / 2.0
    i = np.arange(size_px) - c
    b = (np.hypot(i[:, None], i[None, :]) / CLUTTER_RANGE_PX).astype(np.int32)
    b.setflags(write=False)
    return b


def clutter_mask(image: np.ndarray, k: float, threshold: float) -> np.ndarray:
    """uint8 (0/1) mask of a heading-up Cartesian image: 1 where a pixel reaches its range's clutter level.

    The level (``range_clutter_level`` over ``CLUTTER_AZIMUTHS`` bearings in range bins of
    ``CLUTTER_RANGE_PX`` pixels) is never below ``threshold``; only the central disc where clutter lifts it above ``threshold``
    is compared pixel by pixel, outside it the mask is simply ``image >= threshold``.
    """
    if image.dtype != np.uint8:
        raise ValueError(f"clutter_mask needs a uint8 image, got {image.dtype}")
    size = image.shape[0]
    _, mask = cv2.threshold(image, float(threshold) - 1.0, 1, cv2.THRESH_BINARY)
    if k <= 0:
        return mask
    n_range = max(size // (2 * CLUTTER_RANGE_PX), 1)
    polar = cartesian_to_polar(image, 1.0, n_azimuth=CLUTTER_AZIMUTHS, n_range=n_range,
                               max_range_m=float(n_range * CLUTTER_RANGE_PX), interpolation=cv2.INTER_NEAREST)
    level = range_clutter_level(polar, k, threshold, azimuth_step=1, smooth_bins=3)
    raised = np.flatnonzero(level > threshold)
    if raised.size == 0:
        return mask
    r = (int(raised.max()) + 1) * CLUTTER_RANGE_PX + 1
    c0, c1 = max(size // 2 - r, 0), min(size // 2 + r, size)
    bins = np.minimum(_range_bin(size)[c0:c1, c0:c1], n_range - 1)
    mask[c0:c1, c0:c1] &= (image[c0:c1, c0:c1] >= level[bins]).astype(np.uint8)
    return mask
