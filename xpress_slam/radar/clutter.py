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
CLUTTER_RANGE_BINS = 256
"""Range bins of a Cartesian image's clutter level over its inscribed circle (4 px each at 2048 px;
one byte indexes them, so the per-pixel threshold is one ``cv2.LUT``); smoothed over 3 bins."""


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
def _range_bin(size_px: int, bin_px: float) -> np.ndarray:
    """uint8 per pixel: the clutter range bin its distance from the centre falls in (clipped at 255)."""
    c = (size_px - 1) / 2.0
    i = np.arange(size_px) - c
    b = np.minimum(np.hypot(i[:, None], i[None, :]) / bin_px, CLUTTER_RANGE_BINS - 1).astype(np.uint8)
    b.setflags(write=False)
    return b


def clutter_mask(image: np.ndarray, k: float, threshold: float) -> np.ndarray:
    """uint8 (0/1) mask of a heading-up Cartesian image: 1 where a pixel reaches its range's clutter level.

    The level (``range_clutter_level`` over ``CLUTTER_AZIMUTHS`` bearings in ``CLUTTER_RANGE_BINS``
    range bins) is never below ``threshold``; only the central disc where clutter lifts it above
    ``threshold`` is compared pixel by pixel, outside it the mask is simply ``image >= threshold``.
    Where land fills most bearings at a range (a narrow channel) the median is land, not clutter,
    and the level rises to the land's own brightness there.
    """
    if image.dtype != np.uint8:
        raise ValueError(f"clutter_mask needs a uint8 image, got {image.dtype}")
    size = image.shape[0]
    _, mask = cv2.threshold(image, float(threshold) - 1.0, 1, cv2.THRESH_BINARY)
    if k <= 0:
        return mask
    bin_px = (size / 2.0) / CLUTTER_RANGE_BINS
    polar = cartesian_to_polar(image, 1.0, n_azimuth=CLUTTER_AZIMUTHS, n_range=CLUTTER_RANGE_BINS,
                               max_range_m=size / 2.0, interpolation=cv2.INTER_NEAREST)
    level = range_clutter_level(polar, k, threshold, azimuth_step=1, smooth_bins=3)
    raised = np.flatnonzero(level > threshold)
    if raised.size == 0:
        return mask
    r = int(np.ceil((raised.max() + 1) * bin_px)) + 1
    c0, c1 = max(size // 2 - r, 0), min(size // 2 + r, size)
    # integer threshold per bin (pixels are integers: >= level <=> >= ceil(level)), looked up per pixel
    table = np.ceil(level)
    bins = _range_bin(size, bin_px)[c0:c1, c0:c1]
    keep = cv2.compare(image[c0:c1, c0:c1], cv2.LUT(bins, np.clip(table, 0, 255).astype(np.uint8)), cv2.CMP_GE)
    if table.max() > 255:  # a level above 255 passes no pixel, not even a saturated one
        keep[cv2.LUT(bins, np.where(table > 255, 255, 0).astype(np.uint8)) > 0] = 0
    crop = mask[c0:c1, c0:c1]
    cv2.bitwise_and(crop, keep, dst=crop)  # 0/1 & 0/255 -> 0/1
    return mask
