"""The clutter front-end and range-adaptive sea-clutter thresholds (pure functions, no I/O).

``ClutterFilter`` is the one front-end every stage shares: it separates compact strong returns (land
faces, vessels, buoys) from diffuse clutter (rain, sea) and zeroes the clutter in the image before
the point extraction, XPRESS or a baseline sees it (``ClutterFilterConfig``). It is a leading-window
CA-CFAR over range and azimuth in the log (display) domain - the software counterpart of a radar's
FTC, which differentiates the video along range so that only the rising edge of an extended return
is left - with a hold along range, so that the body of an island behind its face stays.

Scan-to-scan correlation (``scan_correlate``, applied by ``datasets.filtered`` over a sequence): a
sea spike is as compact and as bright as a small vessel in one turn, but it lives about a second,
while land and moored vessels are there again in the next turn. The neighbouring turn's detections
are warped onto the current turn by the ego-motion between them (``turn_alignment``: yaw from the
circular cross-correlation of the polar images, ``radar.rotation``, then translation by phase
correlation of the downsampled images) and dilated by a tolerance; a detection is kept only where
a neighbour's dilated detections cover it.

The range-level threshold below predates it:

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

from .config import ClutterFilterConfig
from .polar import cartesian_to_polar, polar_to_cartesian
from .rotation import azimuth_spectrum, rotation_from_spectra

# The front-end's detector: values chosen on the simulator's weather scenarios (docs/weather.md), not settings
POLAR_AZIMUTHS = 720
"""Azimuth bins of the front-end's polar image (0.5 deg: a third of the X-band beam)."""
POLAR_RANGE_BIN_PX = 2.0
"""Range bin of that polar image in image pixels."""
CELL_M = 10.0
"""Range length of the smoothing of the cell under test (about a resolution cell)."""
CELL_AZIMUTH_DEG = 1.0
"""Azimuth width of that smoothing (about the beam)."""
TRAIN_M = 150.0
"""Range depth of the leading training window."""
GUARD_M = 30.0
"""Range gap between the cell and its training window: more than the pulse length, so the
echo's own ramp is not its background."""
TRAIN_AZIMUTH_DEG = 2.0
"""Azimuth width of the training window."""
SPREAD_K = 0.0
"""Training level = window mean + this many standard deviations (log); 0 = the mean alone.
A higher level for spiky clutter (K-distributed sea, speckled rain), off by default."""
MIN_EXTENT_M = 40.0
"""Echoes shorter than this in range are dropped: sea spikes last about a pulse length, a land face and a
vessel's hull longer (a lone buoy in clutter is lost with them)."""
HOLD_DB = 3.0
"""An echo continues outward while this far (dB) above the level in front of its start."""
GAP_M = 30.0
"""Dips in an echo shorter than this do not end it (speckle, a ridge's back slope)."""
CARRY_M = 300.0
"""Behind an echo, a new one may start from its level for this far (an island's body after a
dark valley)."""
RISE_DB = 7.0
"""Mean rise (dB) an echo needs over the level in front of it, else it is clutter."""
QUIET_DB = 2.0
"""Echoes over a training level below this (dB) skip the compactness test: clear water has
no clutter to mistake them for (a buoy, a small boat)."""
MIN_INTENSITY = 1
"""Pixels below this display count are left as they are (noise: nothing to judge)."""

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


def _forward_fill_start(start: np.ndarray, stop: np.ndarray, value: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Along each row (range), per cell: whether the last marker at or before it is a start (not a
    stop), and the ``value`` at that start. ``start`` wins over ``stop`` in the same cell."""
    n = start.shape[1]
    col = np.arange(n, dtype=np.int32)[None, :]
    last_start = np.maximum.accumulate(np.where(start, col, -1), axis=1)
    last_stop = np.maximum.accumulate(np.where(stop & ~start, col, -1), axis=1)
    inside = last_start > last_stop
    rows = np.arange(start.shape[0])[:, None]
    at = value[rows, np.maximum(last_start, 0)]
    return inside, at


def compact_echo_mask(polar: np.ndarray, range_bin_m: float, cfg: ClutterFilterConfig) -> np.ndarray:
    """Boolean (n_azimuth, n_range) mask of the compact strong returns of a uint8 polar image.

    Start: the cell under test (a box of ``CELL_M`` x ``CELL_AZIMUTH_DEG``) reaches the mean of its
    leading training window (``TRAIN_M`` deep, ``GUARD_M`` in front of it, ``TRAIN_AZIMUTH_DEG``
    wide) plus ``cfg.margin_db``. Hold: outward from a start while the cell stays ``HOLD_DB`` above the
    start's training level (and at ``MIN_INTENSITY``). Circular in azimuth.
    """
    n_az, n_r = polar.shape
    az_per_deg = n_az / 360.0
    cell_r = max(1, int(round(CELL_M / range_bin_m)))
    cell_a = max(1, int(round(CELL_AZIMUTH_DEG * az_per_deg)))
    train_r = max(1, int(round(TRAIN_M / range_bin_m)))
    train_a = max(1, int(round(TRAIN_AZIMUTH_DEG * az_per_deg)))
    guard = int(round(GUARD_M / range_bin_m))
    pad = max(cell_a, train_a)
    img = cv2.copyMakeBorder(polar.astype(np.float32), pad, pad, 0, 0, cv2.BORDER_WRAP)
    cut = slice(pad, pad + n_az)
    cell = cv2.blur(img, (cell_r, cell_a), borderType=cv2.BORDER_REPLICATE)[cut]
    mean = cv2.blur(img, (train_r, train_a), borderType=cv2.BORDER_REPLICATE)[cut]
    if SPREAD_K > 0:  # spiky clutter (K-distributed sea, speckled rain) spreads more: a higher level
        sq = cv2.blur(img * img, (train_r, train_a), borderType=cv2.BORDER_REPLICATE)[cut]
        mean += np.float32(SPREAD_K) * np.sqrt(np.maximum(sq - mean * mean, 0.0))
    # the training window of column j spans [j - guard - train_r, j - guard): centre j - guard - train_r / 2
    shift = guard + (train_r + 1) // 2
    level = np.zeros_like(mean)
    if shift < n_r:
        level[:, shift:] = mean[:, : n_r - shift]
        # nearer than one full training window in front: the nearest full window (the first bins
        # were compared with a level of 0 before, so the clutter round the ship started echoes that
        # then held outward and, on 'quiet' water in front, skipped the compactness test)
        level[:, :shift] = level[:, shift:shift + 1]
    counts = np.float32(cfg.counts_per_db)
    visible = cell >= np.float32(MIN_INTENSITY)
    margin, hold_db = np.float32(cfg.margin_db) * counts, np.float32(HOLD_DB) * counts
    quiet = np.float32(QUIET_DB) * counts
    start = visible & (cell >= level + margin)
    inside, _ = _hold(start, visible, cell, level, hold_db, int(round(GAP_M / range_bin_m)))
    carry = int(round(CARRY_M / range_bin_m))
    if carry > 0 and inside.any():
        # behind an echo (an island's body after a dark valley) the level in front of the echo's start
        # still applies for carry_m: the training window there lies on the echo itself
        n = start.shape[1]
        col = np.arange(n, dtype=np.int32)[None, :]
        rows = np.arange(start.shape[0])[:, None]
        last_start = np.maximum.accumulate(np.where(start, col, -1), axis=1)
        last_in = np.maximum.accumulate(np.where(inside, col, -1), axis=1)
        carried = np.where(last_start >= 0, level[rows, np.maximum(last_start, 0)], np.inf)
        near = (last_in >= 0) & (col - last_in <= carry)
        level = np.where(near, np.minimum(level, carried), level)  # restarts hold to the carried level too
        start = visible & (cell >= level + margin)
    inside, start_level = _hold(start, visible, cell, level, hold_db, int(round(GAP_M / range_bin_m)))
    return _keep_compact(inside, cell, start_level, int(round(MIN_EXTENT_M / range_bin_m)),
                         np.float32(RISE_DB) * counts, quiet)


def _hold(start: np.ndarray, visible: np.ndarray, cell: np.ndarray, level: np.ndarray, hold: np.float32,
          gap: int) -> tuple[np.ndarray, np.ndarray]:
    """Cells of the echoes that begin at ``start``: outward while ``hold`` above the start's level
    (dips of up to ``gap`` bins bridged) and visible; and the start's level per cell."""
    inside, start_level = _forward_fill_start(start, ~visible, level)
    ok = inside & (cell >= start_level + hold)
    if gap > 0:
        kernel = np.ones((1, gap + 1), np.uint8)
        ok = cv2.erode(cv2.dilate(ok.view(np.uint8), kernel), kernel).astype(bool)
    inside, start_level = _forward_fill_start(start, ~visible | ~ok, level)
    return inside & visible, start_level


def _keep_compact(mask: np.ndarray, cell: np.ndarray, start_level: np.ndarray, min_bins: int, min_rise: np.float32,
                  quiet: np.float32) -> np.ndarray:
    """The connected echoes (8-connectivity, polar) at least ``min_bins`` long in range whose mean rise
    over the level in front of them is at least ``min_rise``; echoes on quiet water (mean level in
    front below ``quiet``: no clutter to mistake them for) are kept whatever their size.

    A land face or a hull stands well above the water in front of it all along; a run that a sea
    spike started and the clutter around it carried on sits barely above its clutter.
    """
    if not mask.any():
        return mask
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
    lab = labels[mask]
    size = np.maximum(np.bincount(lab, minlength=n), 1)
    front = np.bincount(lab, start_level[mask], n) / size
    mean_rise = np.bincount(lab, cell[mask], n) / size - front
    ok = ((stats[:, cv2.CC_STAT_WIDTH] >= max(min_bins, 1)) & (mean_rise >= min_rise)) | (front < quiet)
    ok[0] = False  # columns are range bins; label 0 is the background
    return ok[labels]


def _as_uint8(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim != 2 or image.shape[0] != image.shape[1]:
        raise ValueError(f"radar images must be square and single-channel, got shape {image.shape}")
    return image if image.dtype == np.uint8 else np.clip(image, 0, 255).astype(np.uint8)


def _polar_of(small: np.ndarray, n_azimuth: int) -> np.ndarray:
    half = small.shape[0] / 2.0
    return cartesian_to_polar(small, 1.0, n_azimuth=n_azimuth, n_range=int(half), max_range_m=half)


def _rotation(yaw_rad: float, size: int) -> np.ndarray:
    """3 x 3 pixel affine turning a heading-up image's echoes as the ship's yaw ``yaw_rad`` (ccw)
    turns them: bearings (clockwise from the bow) grow by it, the echoes turn clockwise."""
    c = (size - 1) / 2.0
    return np.vstack([cv2.getRotationMatrix2D((c, c), -float(np.rad2deg(yaw_rad)), 1.0), [0.0, 0.0, 1.0]])


def turn_alignment(prev: np.ndarray, cur: np.ndarray, n_azimuth: int = 720, rounds: int = 2) -> np.ndarray:
    """3 x 3 affine (pixels of these images) that warps turn ``prev`` onto turn ``cur`` (same shape,
    heading-up, own ship at the centre): the ego-motion between the two turns, from the images alone.

    Each round: the yaw from the circular cross-correlation of the polar images about the centre
    (``radar.rotation``), then the translation from the phase correlation of the turned ``prev``
    with ``cur``; the next round starts from ``prev`` warped by what the previous found (the
    translation biases the yaw of near echoes abeam).
    """
    size = prev.shape[0]
    cur_f = np.asarray(cur, np.float32)
    spec_cur = azimuth_spectrum(_polar_of(cur_f, n_azimuth))
    window = cv2.createHanningWindow(cur_f.shape[::-1], cv2.CV_32F)
    total = np.eye(3)
    warped = np.asarray(prev, np.float32)
    for _ in range(max(int(rounds), 1)):
        yaw = rotation_from_spectra(azimuth_spectrum(_polar_of(warped, n_azimuth)), spec_cur, n_azimuth).yaw_rad
        step = _rotation(yaw, size)
        turned = cv2.warpAffine(warped, step[:2], (size, size), flags=cv2.INTER_LINEAR)
        (dx, dy), _ = cv2.phaseCorrelate(turned, cur_f, window)
        step = np.array([[1.0, 0.0, dx], [0.0, 1.0, dy], [0.0, 0.0, 1.0]]) @ step
        total = step @ total
        warped = cv2.warpAffine(np.asarray(prev, np.float32), total[:2], (size, size), flags=cv2.INTER_LINEAR)
    return total


def upscale_alignment(affine: np.ndarray, factor: int) -> np.ndarray:
    """An affine found on images downsampled by ``factor`` (area average) as one on the full images."""
    b = 0.5 / factor - 0.5  # full pixel u -> small pixel u / factor + b
    down = np.array([[1.0 / factor, 0.0, b], [0.0, 1.0 / factor, b], [0.0, 0.0, 1.0]])
    return np.linalg.inv(down) @ affine @ down


def scan_correlate(detections: np.ndarray, neighbours: list[tuple[np.ndarray, np.ndarray]], tolerance_px: float,
                   require_all: bool = False, component_share: float = 1.0) -> np.ndarray:
    """The detections of one turn that a neighbouring turn confirms (boolean, image shape).

    ``neighbours``: (detections of a neighbouring turn, 3 x 3 affine warping that turn onto this one,
    ``turn_alignment``). A detection is confirmed where a neighbour's detections, warped and dilated
    by ``tolerance_px``, cover it: by any neighbour, or by every one with ``require_all``. A
    connected detection (8-connectivity) of which at least ``component_share`` is confirmed is kept
    whole (the single-frame detector misses a few pixels of a land face from one turn to the next).
    Without neighbours the detections are returned as they are (the single-frame result).
    """
    if not neighbours:
        return detections
    size = detections.shape[::-1]
    r = max(int(round(tolerance_px)), 0)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    out = None
    for mask, affine in neighbours:
        seen = cv2.warpAffine(mask.view(np.uint8) if mask.dtype == bool else mask.astype(np.uint8),
                              np.asarray(affine, np.float64)[:2], size, flags=cv2.INTER_NEAREST)
        if r > 0:
            seen = cv2.dilate(seen, kernel)
        seen = seen > 0
        out = seen if out is None else (out & seen if require_all else out | seen)
    confirmed = detections & out
    if component_share >= 1.0 or not confirmed.any():
        return confirmed
    n, labels = cv2.connectedComponents(detections.view(np.uint8) if detections.dtype == bool
                                        else detections.astype(np.uint8), connectivity=8)
    size = np.bincount(labels[detections], minlength=n)
    share = np.bincount(labels[confirmed], minlength=n) / np.maximum(size, 1)
    whole = share >= max(float(component_share), 1e-9)
    whole[0] = False
    return confirmed | whole[labels]


class ClutterFilter:
    """The shared clutter front-end: a heading-up Cartesian image -> the same image with diffuse
    clutter (rain, sea) set to 0 and compact returns (land, vessels, buoys) kept as they were."""

    def __init__(self, config: ClutterFilterConfig | None = None):
        self.config = config or ClutterFilterConfig()

    def keep_mask(self, image: np.ndarray, resolution_m: float, min_range_m: float = 0.0) -> np.ndarray:
        """Boolean mask (image shape) of the pixels the front-end keeps: its detections (``detections``)
        and the pixels too dark to judge (below ``MIN_INTENSITY``)."""
        image = _as_uint8(image)
        return self.detections(image, resolution_m, min_range_m) | (image < MIN_INTENSITY)

    def detections(self, image: np.ndarray, resolution_m: float, min_range_m: float = 0.0) -> np.ndarray:
        """Boolean mask (image shape) of the compact echoes of one turn (``compact_echo_mask``).

        Inside the blind zone (``min_range_m``) the image is dark by construction, not quiet: the
        mean of the first ``TRAIN_M`` beyond it (over the training window's azimuth width) stands in
        for it, so the clutter round the ship is judged against itself (one speckled bin at the
        blind edge standing in left a dark training window on many bearings).
        """
        image = _as_uint8(image)
        size = image.shape[0]
        max_range = size / 2.0 * resolution_m * np.sqrt(2.0)
        n_range = int(np.ceil(size / 2.0 * np.sqrt(2.0) / POLAR_RANGE_BIN_PX))
        polar = cartesian_to_polar(image, resolution_m, n_azimuth=POLAR_AZIMUTHS, n_range=n_range,
                                   max_range_m=max_range)
        blind = min(int(np.ceil(min_range_m / (max_range / n_range))), n_range - 1)
        if blind > 0:
            depth = max(1, int(round(TRAIN_M / (max_range / n_range))))
            ahead = polar[:, blind:blind + depth].astype(np.float32).mean(axis=1, keepdims=True)
            width = max(1, int(round(TRAIN_AZIMUTH_DEG * POLAR_AZIMUTHS / 360.0)))
            ahead = cv2.blur(cv2.copyMakeBorder(ahead, width, width, 0, 0, cv2.BORDER_WRAP), (1, width))[width:-width]
            polar[:, :blind] = np.clip(np.rint(ahead), 0, 255).astype(polar.dtype)
        mask = compact_echo_mask(polar, max_range / n_range, self.config)
        mask[:, :blind] = False
        mask = mask.astype(np.uint8) * np.uint8(255)
        cart = polar_to_cartesian(mask, resolution_m, size, max_range)
        return (cart > 0) & (image >= MIN_INTENSITY)

    def __call__(self, image: np.ndarray, resolution_m: float, min_range_m: float = 0.0) -> np.ndarray:
        """The image with the pixels outside ``keep_mask`` set to 0 (a new array)."""
        image = np.asarray(image)
        return np.where(self.keep_mask(image, resolution_m, min_range_m), image, 0).astype(image.dtype)
