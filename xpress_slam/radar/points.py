"""Radar frame -> 2-D points in metres in the vessel frame (x bow, y port). Pure functions, no I/O.

The Cartesian frame is resampled to polar (``radar.polar.frame_polar``: row i = bearing
``360 i / n_azimuth`` clockwise from the bow), each azimuth is searched along range, and each detection
(bearing b, range r) becomes the point ``x = r cos b, y = -r sin b``. Detectors:

* ``leading_edge`` (default): the first bin of each run of at least ``MIN_ECHO_BINS`` bins at or above
  ``threshold``, the ``k_per_azimuth`` nearest per azimuth. X-band echoes are smeared in range by the
  pulse length; their near edge is the target's near face, sharp and repeatable from turn to turn,
  whereas taking every echo pixel weights the smear and leaves identity as a near-optimum of ICP.
* ``k_strongest``: the ``k_per_azimuth`` brightest bins at or above ``threshold`` per azimuth.
* ``cfar``: cell-averaging CFAR along range (training cells either side, guard cells), then the
  leading edge of each detected run.

Edges are only kept where the bin before them is below threshold, so an echo that starts inside the
blind zone (sea clutter round the own ship) does not create a false edge at ``min_range_m`` that
would stay still in the vessel frame and pull the odometry to zero motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..types import RadarFrame
from .clutter import range_clutter_level
from .config import PointsConfig
from .polar import frame_polar


MIN_GAP_BINS = 4
"""An edge follows at least this many range bins without echo: a speckle gap inside an island's
echo is not a leading edge."""
SUBPIXEL = True
"""Place each edge at the interpolated threshold crossing, not at the bin centre."""
CFAR_WINDOW_BINS = 16
"""CA-CFAR (``detector: cfar``) training cells on each side along range."""
CFAR_GUARD_BINS = 4
"""CA-CFAR guard cells on each side along range."""
CFAR_SCALE = 2.0
"""CA-CFAR: a detection exceeds this times the mean of its training cells (and ``threshold``)."""
N_AZIMUTH = 1024
"""Azimuth bins of the point extraction's polar resampling (0.35 deg: finer than an X-band beam, 1-2 deg)."""
MIN_ECHO_BINS = 2
"""An echo spans at least this many range bins (no single-bin speckle)."""


@dataclass(frozen=True)
class PolarGeometry:
    """How a frame was resampled to polar: bin sizes and the usable range-bin interval."""

    n_azimuth: int
    n_range: int
    range_bin_m: float
    first_bin: int
    """First range bin whose centre is at or beyond min_range_m."""
    last_bin: int
    """Last range bin whose centre is at or before max_range_m (inclusive)."""
    range_offset_m: float = 0.0
    """Subtracted from every detection's range (``PointsConfig.range_offset_m``)."""

    def bin_range_m(self, bins: np.ndarray) -> np.ndarray:
        """Range of (fractional) bin indices, bin centres at (j + 0.5) * range_bin_m."""
        return (np.asarray(bins, float) + 0.5) * self.range_bin_m


def polar_geometry(frame: RadarFrame, cfg: PointsConfig) -> PolarGeometry:
    """The polar sampling of a frame under ``cfg``: the radar's range annulus (its settings' min and max range)."""
    s = frame.settings
    size = frame.image.shape[0]
    range_bin = float(s.resolution_m)  # the range bin: the image resolution (finer adds nothing)
    max_range = float(s.max_range_m)
    max_range = min(max_range, size / 2.0 * s.resolution_m * np.sqrt(2.0))
    min_range = float(s.min_range_m)
    n_range = int(np.ceil(max_range / range_bin))
    centres = (np.arange(n_range) + 0.5) * range_bin
    first = int(np.searchsorted(centres, min_range, side="left"))
    last = int(np.searchsorted(centres, max_range, side="right")) - 1
    offset = cfg.range_offset_m if cfg.range_offset_m is not None else 0.5 * float(s.pulse_length_m or 0.0)
    return PolarGeometry(N_AZIMUTH, n_range, range_bin, max(first, 1), last, float(offset))


def polar_image(frame: RadarFrame, cfg: PointsConfig) -> tuple[np.ndarray, PolarGeometry]:
    """The frame as the point extraction's (n_azimuth, n_range) uint8 polar image and its geometry."""
    geo = polar_geometry(frame, cfg)
    polar, _ = frame_polar(frame, geo.n_azimuth, geo.n_range, geo.n_range * geo.range_bin_m)
    return polar, geo


def _azimuth_bins(width_deg: float, n_azimuth: int) -> int:
    return int(round(width_deg / 360.0 * n_azimuth))


def _open_along_azimuth(mask: np.ndarray, width_bins: int) -> np.ndarray:
    """Morphological opening along azimuth (circular): keeps echoes at least ``width_bins`` wide.

    Every real echo is smeared over at least the antenna's beam width in azimuth; sea-clutter spikes
    and radial clutter streaks are narrower, and they decorrelate from turn to turn.
    """
    if width_bins <= 1:
        return mask
    pad = width_bins
    m = np.concatenate([mask[-pad:], mask, mask[:pad]]).view(np.uint8)
    kernel = np.ones((width_bins, 1), np.uint8)
    opened = cv2.dilate(cv2.erode(m, kernel), kernel)
    return opened[pad:-pad].astype(bool)


def _first_k_per_row(az: np.ndarray, k: int) -> np.ndarray:
    """Mask of the first k entries of each row in row-sorted (azimuth, range) detections."""
    if len(az) == 0:
        return np.zeros(0, bool)
    starts = np.flatnonzero(np.r_[True, az[1:] != az[:-1]])
    run_len = np.diff(np.r_[starts, len(az)])
    rank = np.arange(len(az)) - np.repeat(starts, run_len)
    return rank < k


def _leading_edges(mask: np.ndarray, geo: PolarGeometry, k: int, min_bins: int,
                   min_gap: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(azimuth, range-bin) indices of the first k run starts per azimuth inside the range gates.

    A run start is a set bin after at least ``min_gap`` unset ones, followed by at least
    ``min_bins - 1`` more set bins (a dark speckle gap inside an island is not a leading edge).
    """
    lo, hi = geo.first_bin, geo.last_bin + 1
    inner = mask[:, lo:hi]
    rising = inner & ~mask[:, lo - 1: hi - 1]
    az, rb = np.nonzero(rising)
    rb = rb + lo
    if min_bins > 1 and len(az):
        ok = np.ones(len(az), bool)
        n = mask.shape[1]
        for d in range(1, min_bins):
            ok &= mask[az, np.minimum(rb + d, n - 1)]
        az, rb = az[ok], rb[ok]
    if min_gap > 1 and len(az):
        ok = np.ones(len(az), bool)
        for d in range(2, min_gap + 1):
            ok &= ~mask[az, np.maximum(rb - d, 0)]
        az, rb = az[ok], rb[ok]
    keep = _first_k_per_row(az, k)
    return az[keep], rb[keep]


def _cfar_threshold(polar_f: np.ndarray) -> np.ndarray:
    """Per-bin CA-CFAR threshold: scale x the mean of the training cells on both sides along range."""
    w, g = CFAR_WINDOW_BINS, CFAR_GUARD_BINS
    n = polar_f.shape[1]
    cs = np.zeros((polar_f.shape[0], n + 1), np.float32)
    np.cumsum(polar_f, axis=1, out=cs[:, 1:])
    j = np.arange(n)

    def box(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # sum and count over [lo, hi)
        lo, hi = np.clip(lo, 0, n), np.clip(hi, 0, n)
        return cs[:, hi] - cs[:, lo], (hi - lo).astype(np.float32)

    outer, n_outer = box(j - w - g, j + w + g + 1)
    inner, n_inner = box(j - g, j + g + 1)
    cells = np.maximum(n_outer - n_inner, 1.0)
    mean = (outer - inner) / cells
    return CFAR_SCALE * mean


def points_from_polar(polar: np.ndarray, geo: PolarGeometry, cfg: PointsConfig,
                      return_bearing: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Detections of a polar image -> (N, 2) float64 vessel-frame points in metres; with
    ``return_bearing`` also each point's (N,) bearing in radians clockwise from the bow (the spoke it was
    seen in, which says when in the antenna's turn it was seen)."""
    if polar.shape != (geo.n_azimuth, geo.n_range):
        raise ValueError(f"polar image is {polar.shape}, geometry says {(geo.n_azimuth, geo.n_range)}")
    thr = float(cfg.threshold)
    if cfg.detector == "k_strongest":
        gated = np.zeros(polar.shape, np.int16)
        gated[:, geo.first_bin: geo.last_bin + 1] = polar[:, geo.first_bin: geo.last_bin + 1]
        gated[gated < thr] = -1
        k = min(cfg.k_per_azimuth, polar.shape[1])
        top = np.argpartition(-gated, k - 1, axis=1)[:, :k]
        az = np.repeat(np.arange(polar.shape[0]), k)
        rb = top.ravel()
        ok = gated[az, rb] >= 0
        az, rb = az[ok], rb[ok].astype(float)
    else:
        if cfg.detector == "cfar":
            pf = polar.astype(np.float32)
            local = np.maximum(_cfar_threshold(pf), thr)
            mask = pf >= local
        else:
            local = None
            if cfg.clutter_k > 0:
                level = range_clutter_level(polar, cfg.clutter_k, cfg.threshold)
                mask = polar >= level[None, :]
                local = np.broadcast_to(level[None, :], polar.shape)
            else:
                mask = polar >= thr
        mask = _open_along_azimuth(mask, _azimuth_bins(cfg.min_echo_azimuth_deg, geo.n_azimuth))
        az, rb_i = _leading_edges(mask, geo, cfg.k_per_azimuth, MIN_ECHO_BINS, MIN_GAP_BINS)
        rb = rb_i.astype(float)
        if SUBPIXEL and len(rb):
            lo = polar[az, rb_i - 1].astype(float)
            hi = polar[az, rb_i].astype(float)
            level = thr if local is None else local[az, rb_i].astype(float)
            frac = np.clip((level - lo) / np.maximum(hi - lo, 1e-6), 0.0, 1.0)
            rb = rb_i - 1.0 + frac
    bearing = az.astype(float) * (2.0 * np.pi / geo.n_azimuth)
    rng = geo.bin_range_m(rb)
    if geo.range_offset_m:
        rng = np.maximum(rng - geo.range_offset_m, 0.0)
    pts = np.stack([rng * np.cos(bearing), -rng * np.sin(bearing)], axis=-1)
    return (pts, bearing) if return_bearing else pts


def extract_points(frame: RadarFrame, cfg: PointsConfig) -> np.ndarray:
    """A radar frame -> (N, 2) float64 points in metres in the vessel frame (x bow, y port)."""
    polar, geo = polar_image(frame, cfg)
    return points_from_polar(polar, geo, cfg)


def voxel_subsample(points: np.ndarray, voxel_size_m: float) -> np.ndarray:
    """One point per occupied voxel (the first one met), order kept; (N, 2) -> (M, 2)."""
    points = np.asarray(points, float)
    if len(points) == 0:
        return points.reshape(0, 2)
    return points[voxel_subsample_index(points, voxel_size_m)]


def voxel_subsample_index(points: np.ndarray, voxel_size_m: float) -> np.ndarray:
    """Indices (sorted) of the points ``voxel_subsample`` keeps."""
    if len(points) == 0:
        return np.zeros(0, np.int64)
    cells = np.floor(np.asarray(points, float) / voxel_size_m).astype(np.int64)
    key = (cells[:, 0] << 32) ^ (cells[:, 1] & 0xFFFFFFFF)
    _, first = np.unique(key, return_index=True)
    return np.sort(first)
