"""XPRESS: the X-band radar place-recognition descriptor of the paper (section III).

binarise -> mask the blind zone -> connected components (8-connectivity) -> drop small clusters ->
one ellipse per cluster from its pixel moments (the "elliptical scan shaping", I_cart = the union of
the ellipse outlines) -> polar transform about the own ship -> V_ESS = sum over azimuth per range bin
(rotation invariant), plus the cluster count l_F used as the retrieval prefilter.

The paper transforms the outline *curves* to (r, phi) and sums the resulting polar image I_polar over
azimuth (its eqs. for r(t), phi(t) and I_polar). ``polar_histogram = "curve"`` (default) does exactly
that: I_polar is the set of cells of an (n_azimuth x N) polar grid the parametric outlines pass
through, V_ESS[k] the number of cells occupied in range bin k. ``"image"`` instead resamples the drawn
Cartesian outline image I_cart to polar, which weights every outline pixel by 1/r (the density at
which a polar grid samples a Cartesian image): near-range clusters then dominate V_ESS.

Ellipses are in image coordinates: x = column, y = row (pointing down), theta measured from +x
towards +y, i.e. the angle ``cv2.ellipse`` takes; a, b are the semi-axes (a = 2 sqrt(lambda_1)).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from ..radar.clutter import clutter_mask
from ..radar.polar import range_mask
from ..types import RadarFrame
from .base import Match, PlaceRecognizer, l2_normalize
from .config import PlaceRecognitionConfig, XpressConfig
from .database import ClusterCountIndex


CURVE_AZIMUTHS = 180
"""Azimuth cells of the 'curve' polar grid (2 deg, about the X-band beam)."""
ELLIPSE_THICKNESS_PX = 1
"""Line width of the drawn ellipse outlines (the 'image' histogram and the figures)."""


@dataclass
class XpressDescriptor:
    """V_ESS, the cluster count and the ellipses of one frame."""

    histogram: np.ndarray
    """(N,) float32 V_ESS: ellipse-outline intensity summed over azimuth per range bin."""
    cluster_count: int
    """l_F: clusters kept after the size filter."""
    ellipses: np.ndarray
    """(l_F, 5) float64 rows (xc, yc, a, b, theta) in pixels / radians (image coordinates)."""
    size_px: int = 0
    """Side of the image the ellipses come from (0: unknown, e.g. a stored map's descriptor)."""
    resolution_m: float = 0.0
    """Metres per pixel of that image (0: unknown); shifted queries need both."""


def binarize(image: np.ndarray, threshold: int, blind_radius_px: float = 0.0, clutter_k: float = 0.0) -> np.ndarray:
    """uint8 mask (0/1) of the echo pixels, with the disc of radius blind_radius_px zeroed.

    An echo is a pixel >= threshold; with ``clutter_k`` > 0 also >= its range's sea-clutter level
    (``radar.clutter.clutter_mask``: median + clutter_k x (75th percentile - median) over azimuth).
    """
    image = np.asarray(image)
    if image.ndim != 2:
        raise ValueError(f"radar images must be single-channel 2-D, got shape {image.shape}")
    if image.dtype != np.uint8:
        image = np.clip(image, 0, 255).astype(np.uint8)
    binary = clutter_mask(image, clutter_k, threshold)
    if blind_radius_px > 0:
        # only the central square holds the blind disc: mask that crop, not the whole image
        size = image.shape[0]
        r = min(int(np.ceil(blind_radius_px)) + 1, size // 2)
        c0, c1 = size // 2 - r, size // 2 + r
        binary[c0:c1, c0:c1] &= _outside_disc(size, float(blind_radius_px))[c0:c1, c0:c1]
    return binary


@lru_cache(maxsize=8)
def _outside_disc(size_px: int, radius_px: float) -> np.ndarray:
    # range_mask works in metres; 1 m per pixel makes its radii pixels
    mask = range_mask(size_px, 1.0, radius_px, float(size_px)).astype(np.uint8)
    mask.setflags(write=False)
    return mask


def cluster_ellipses(binary: np.ndarray, min_cluster_size_px: int = 1) -> np.ndarray:
    """CCL with 8-connectivity, then one moment ellipse per cluster of >= min_cluster_size_px pixels.

    The moments of all clusters at once come from ``np.bincount`` over the labels of the echo pixels
    (no Python loop over pixels or clusters).
    Returns (l_F, 5): xc, yc, a, b, theta (see the module docstring).
    """
    # two-pass labelling with 8-connectivity (Grana's block-based variant of the paper's algorithm)
    n_labels, labels = cv2.connectedComponentsWithAlgorithm(binary, 8, cv2.CV_32S, cv2.CCL_GRANA)
    if n_labels <= 1:
        return np.zeros((0, 5))
    pts = cv2.findNonZero(binary).reshape(-1, 2)  # (x, y) of the echo pixels only, not the whole image
    lab = labels.ravel().take(pts[:, 1].astype(np.intp) * binary.shape[1] + pts[:, 0]).astype(np.intp)
    count = np.bincount(lab, minlength=n_labels).astype(np.float64)
    keep = np.flatnonzero(count >= min_cluster_size_px)
    keep = keep[keep > 0]  # label 0 is the background
    if keep.size == 0:
        return np.zeros((0, 5))
    x = pts[:, 0].astype(np.float64)
    y = pts[:, 1].astype(np.float64)
    # raw moments per cluster in one bincount pass each; float64 keeps the central moments exact
    # to ~1e-9 px^2 for images of a few thousand pixels
    n = count[keep]
    xc = np.bincount(lab, x, n_labels)[keep] / n
    yc = np.bincount(lab, y, n_labels)[keep] / n
    c11 = np.maximum(np.bincount(lab, x * x, n_labels)[keep] / n - xc * xc, 0.0)
    c22 = np.maximum(np.bincount(lab, y * y, n_labels)[keep] / n - yc * yc, 0.0)
    c12 = np.bincount(lab, x * y, n_labels)[keep] / n - xc * yc
    half_trace = 0.5 * (c11 + c22)
    root = 0.5 * np.sqrt((c11 - c22) ** 2 + 4.0 * c12 ** 2)
    lam1 = half_trace + root
    lam2 = np.maximum(half_trace - root, 0.0)
    a = 2.0 * np.sqrt(lam1)
    b = 2.0 * np.sqrt(lam2)
    theta = 0.5 * np.arctan2(2.0 * c12, c11 - c22)
    return np.stack([xc, yc, a, b, theta], axis=1)


def draw_ellipses(ellipses: np.ndarray, size_px: int, thickness_px: int = 1) -> np.ndarray:
    """I_cart: the outlines of the ellipses drawn (value 255) into an empty (size, size) uint8 image."""
    canvas = np.zeros((size_px, size_px), np.uint8)
    for xc, yc, a, b, theta in ellipses:
        box = ((float(xc), float(yc)), (float(2.0 * a), float(2.0 * b)), float(np.degrees(theta)))
        cv2.ellipse(canvas, box, 255, int(thickness_px), lineType=cv2.LINE_8)
    return canvas


MAX_CURVE_SAMPLES = 200_000
"""Samples of one outline at most (an ellipse round the own ship needs the finest azimuth steps)."""
CURVE_BATCH_SAMPLES = 1_000_000
"""Outline samples processed at once (bounds the memory of frames with many large clusters)."""


def polar_curve_histogram(ellipses: np.ndarray, size_px: int, descriptor_size: int, n_azimuth: int) -> np.ndarray:
    """V_ESS from the outline curves: the polar image I_polar of the ellipses, summed over azimuth.

    I_polar is a polar grid of n_azimuth rows by ``ceil(size / 2 / N) x N`` range columns (at least
    the image's own range resolution) over [0, size/2) pixels. Each ellipse x(t), y(t) (paper eq. for
    I_cart) is sampled densely enough that consecutive points are less than half a cell apart in
    range and in azimuth wherever the curve is, moved to (r(t), phi(t)) about the image centre and its
    cells marked; V_ESS[k] counts the marked cells of the k-th group of range columns.
    """
    if len(ellipses) == 0:
        return np.zeros(descriptor_size, np.float32)
    xc, yc, a, b, theta = np.asarray(ellipses, np.float64).T
    half = size_px / 2.0
    c = (size_px - 1) / 2.0
    per_bin = int(np.ceil(half / descriptor_size))
    n_range = per_bin * descriptor_size
    dr = half / n_range
    # the tightest azimuth cell an ellipse meets is at its point nearest the centre
    nearest = np.maximum(np.hypot(xc - c, yc - c) - a, 1.0)
    step = 0.5 * np.minimum(dr, nearest * (2.0 * np.pi / n_azimuth))
    perimeter = np.pi * (3.0 * (a + b) - np.sqrt((3.0 * a + b) * (a + 3.0 * b)))  # Ramanujan
    n = np.minimum(np.ceil(perimeter / step).astype(np.int64) + 8, MAX_CURVE_SAMPLES)
    polar = np.zeros(n_range * n_azimuth, bool)
    # a few large outlines close to the ship need many samples: mark them in bounded batches
    batch = np.cumsum(n) // CURVE_BATCH_SAMPLES
    for k in np.unique(batch):
        sel = np.flatnonzero(batch == k)
        nk = n[sel]
        which = np.repeat(sel, nk)
        first = np.repeat(np.cumsum(nk) - nk, nk)
        t = (np.arange(which.size) - first) * (2.0 * np.pi / n[which])
        cos_t, sin_t = np.cos(t), np.sin(t)
        cos_th, sin_th = np.cos(theta)[which], np.sin(theta)[which]
        x = xc[which] + a[which] * cos_t * cos_th - b[which] * sin_t * sin_th - c
        y = yc[which] + a[which] * cos_t * sin_th + b[which] * sin_t * cos_th - c
        r = np.hypot(x, y)
        inside = r < half
        col = np.minimum((r[inside] / dr).astype(np.intp), n_range - 1)
        row = np.minimum((np.arctan2(y[inside], x[inside]) % (2.0 * np.pi) * (n_azimuth / (2.0 * np.pi)))
                         .astype(np.intp), n_azimuth - 1)
        polar[col * n_azimuth + row] = True
    return polar.reshape(descriptor_size, per_bin * n_azimuth).sum(axis=1).astype(np.float32)


def range_histogram(shaped: np.ndarray, descriptor_size: int) -> np.ndarray:
    """V_ESS: the polar transform of I_cart about the image centre, summed over azimuth, in N range bins.

    The range axis covers [0, size/2) pixels (the inscribed circle), split into N equal bins. The
    azimuth sum of a polar transform samples a pixel at range r about n_azimuth / (2 pi r) times, so
    the sum is computed in closed form - each outline pixel adds its intensity / r to its range bin -
    which is the limit of infinitely many azimuth rows: no one-pixel outline falls between two rows.
    The scale (n_azimuth / 2 pi per range sample) is dropped; the cosine score ignores it.
    """
    size = shaped.shape[0]
    half = size / 2.0
    pts = cv2.findNonZero(shaped)
    if pts is None:
        return np.zeros(descriptor_size, np.float32)
    pts = pts.reshape(-1, 2)
    c = (size - 1) / 2.0
    r = np.hypot(pts[:, 0] - c, pts[:, 1] - c)
    inside = r < half
    r = r[inside]
    value = shaped[pts[inside, 1], pts[inside, 0]].astype(np.float64) / 255.0
    weight = value / np.maximum(r, 0.5)
    # the polar transform interpolates linearly in range: spread each pixel over the triangle of
    # half-width one pixel about its range and give each bin the part of it that falls inside
    width = half / descriptor_size
    first = np.floor((r - 1.0) / width).astype(np.intp)
    hist = np.zeros(descriptor_size, np.float64)
    for k in range(int(np.ceil(2.0 / width)) + 1):
        b = first + k
        part = _triangle_cdf((b + 1) * width - r) - _triangle_cdf(b * width - r)
        ok = (b >= 0) & (b < descriptor_size) & (part > 0)
        hist += np.bincount(b[ok], weight[ok] * part[ok], descriptor_size)
    return hist.astype(np.float32)


def _triangle_cdf(x: np.ndarray) -> np.ndarray:
    """CDF of the unit triangle kernel on [-1, 1]."""
    x = np.clip(x, -1.0, 1.0)
    return np.where(x < 0, 0.5 * (1.0 + x) ** 2, 1.0 - 0.5 * (1.0 - x) ** 2)


def xpress_descriptor(image: np.ndarray, config: XpressConfig | None = None,
                      blind_radius_px: float = 0.0, resolution_m: float = 0.0) -> XpressDescriptor:
    """The XPRESS descriptor of a heading-up Cartesian radar image (own ship at the centre);
    ``resolution_m`` (metres per pixel) is only recorded, for shifted queries."""
    cfg = config or XpressConfig()
    image = np.asarray(image)
    if image.ndim != 2 or image.shape[0] != image.shape[1]:
        raise ValueError(f"radar images must be square and single-channel, got shape {image.shape}")
    binary = binarize(image, cfg.binary_threshold, blind_radius_px,
                      cfg.clutter_k)
    ellipses = cluster_ellipses(binary, cfg.min_cluster_size_px)
    return XpressDescriptor(ellipse_histogram(ellipses, image.shape[0], cfg), int(len(ellipses)), ellipses,
                            int(image.shape[0]), float(resolution_m))


def ellipse_histogram(ellipses: np.ndarray, size_px: int, config: XpressConfig) -> np.ndarray:
    """V_ESS of the ellipses of a (size_px x size_px) image about its centre (``polar_histogram``)."""
    if config.polar_histogram == "curve":
        return polar_curve_histogram(ellipses, size_px, config.descriptor_size, CURVE_AZIMUTHS)
    return range_histogram(draw_ellipses(ellipses, size_px, ELLIPSE_THICKNESS_PX), config.descriptor_size)


@dataclass(frozen=True)
class QueryShifts:
    """Where a query's shifted centres lie (``XpressConfig.query_shifts``): ``directions`` centres evenly
    spaced in azimuth on each ring of ``radii_m`` about the own ship; a shifted centre's cosine is lowered
    by ``penalty_per_100m`` per 100 m of shift."""

    radii_m: tuple[float, ...] = (25.0, 50.0, 75.0, 100.0)
    directions: int = 12
    penalty_per_100m: float = 0.05


QUERY_SHIFTS = QueryShifts()
"""The shifted query centres of inter-session queries. Every extra centre also lifts wrong places; the
penalty keeps a far centre from outscoring the own ship on a near-identical view (complex_island's many
islands). Grid and penalty were chosen on held-out sessions (docs/multi_session.md,
``benchmarks/inter_session_recognition.py --shift-grids``)."""


def query_shift_offsets_px(shifts: QueryShifts, resolution_m: float) -> np.ndarray:
    """(S, 2) image offsets (x, y) in pixels of the shifted query centres, the own ship (0, 0) first,
    then ``shifts.directions`` centres on each ring of ``shifts.radii_m``."""
    out = [np.zeros((1, 2))]
    n = int(shifts.directions)
    angle = 2.0 * np.pi * np.arange(n) / n
    for r in shifts.radii_m:
        if r > 0:
            out.append((r / resolution_m) * np.stack([np.cos(angle), np.sin(angle)], axis=1))
    return np.concatenate(out)


def shifted_histograms(ellipses: np.ndarray, size_px: int, offsets_px: np.ndarray,
                       config: XpressConfig) -> np.ndarray:
    """(S, N) V_ESS of the ellipses summed over range from the image centre moved by each offset (x, y):
    the histogram the own ship would see at that position if it saw the same ellipses."""
    ellipses = np.asarray(ellipses, np.float64).reshape(-1, 5)
    out = np.zeros((len(offsets_px), config.descriptor_size), np.float32)
    for k, (dx, dy) in enumerate(np.asarray(offsets_px, float)):
        moved = ellipses.copy()
        moved[:, 0] -= dx
        moved[:, 1] -= dy
        out[k] = ellipse_histogram(moved, size_px, config)
    return out


def blind_radius_px(frame: RadarFrame) -> float:
    """The blind zone of a frame's radar in pixels."""
    return float(frame.settings.min_range_m / frame.settings.resolution_m)


class XpressRecognizer(PlaceRecognizer):
    """XPRESS database: cluster-count prefilter |l_F - l_Q| <= max(p, r l_Q), nearest V_ESS, cosine score;
    the whole database when the window is empty (``cluster_count_fallback``). ``shifts``: the centres of
    shifted queries (``QUERY_SHIFTS`` unless given)."""

    name = "xpress"
    min_score = -1.0
    """A cosine: the lowest possible, every match is verified."""

    def __init__(self, config: PlaceRecognitionConfig | XpressConfig | None = None,
                 shifts: QueryShifts | None = None):
        if isinstance(config, PlaceRecognitionConfig):
            config = config.xpress
        self.config = config or XpressConfig()
        self.shifts = shifts or QUERY_SHIFTS
        self.index = ClusterCountIndex(self.config.cluster_count_tolerance)

    def describe(self, frame: RadarFrame) -> XpressDescriptor:
        return xpress_descriptor(frame.image, self.config, blind_radius_px(frame), frame.resolution_m)

    def add(self, frame_id: int, descriptor: XpressDescriptor) -> None:
        self.index.add(frame_id, descriptor.cluster_count, l2_normalize(descriptor.histogram))

    def tolerance(self, cluster_count: int) -> int:
        """The cluster-count window of a query: max(p, r l_Q) (``cluster_count_relative``; r = 0: p)."""
        cfg = self.config
        return max(int(cfg.cluster_count_tolerance), int(np.ceil(cfg.cluster_count_relative * cluster_count)))

    def query(self, descriptor: XpressDescriptor, k: int = 1, max_id: int | None = None) -> list[Match]:
        """The k best frames; with ``query_shifts`` scored by their best cosine over the shifted centres
        (each lowered by ``shifts.penalty_per_100m`` for its distance from the own ship)."""
        vecs, penalty = self.query_vectors(descriptor)
        count = descriptor.cluster_count
        tol = self.tolerance(count)
        ids, scores = self.index.query(vecs[0], count, k, max_id, tolerance=tol)
        if len(ids) == 0 and self.config.cluster_count_fallback and len(self.index):
            tol = self.index.max_count_spread()
            ids, scores = self.index.query(vecs[0], count, k, max_id, tolerance=tol)
        if len(vecs) == 1:
            return [Match(int(i), float(s), None) for i, s in zip(ids, scores)]
        best = dict(zip(ids.tolist(), scores.tolist()))
        # the exact top-k of the best score over the shifts lies in the union of each shift's top-k
        for vec, pen in zip(vecs[1:], penalty[1:]):
            ids, scores = self.index.query(vec, count, k, max_id, tolerance=tol)
            for i, s in zip(ids.tolist(), (scores - pen).tolist()):
                if s > best.get(i, -np.inf):
                    best[i] = s
        order = sorted(best.items(), key=lambda t: (-t[1], t[0]))[:k]
        return [Match(int(i), float(s), None) for i, s in order]

    def query_vectors(self, descriptor: XpressDescriptor) -> tuple[np.ndarray, np.ndarray]:
        """((S, N) unit V_ESS, (S,) score penalties) the query searches with: its own (penalty 0), then
        (``query_shifts``, and the descriptor knows its image) those from the shifted centres of
        ``query_shift_offsets_px``."""
        own = l2_normalize(descriptor.histogram)[None]
        cfg = self.config
        if not cfg.query_shifts or descriptor.size_px <= 0 or descriptor.resolution_m <= 0:
            return own, np.zeros(1)
        offsets = query_shift_offsets_px(self.shifts, descriptor.resolution_m)
        shifted = shifted_histograms(descriptor.ellipses, descriptor.size_px, offsets[1:], cfg)
        penalty = self.shifts.penalty_per_100m * np.hypot(*offsets.T) * descriptor.resolution_m / 100.0
        return np.concatenate([own, l2_normalize(shifted)]), penalty

    def __len__(self) -> int:
        return len(self.index)
