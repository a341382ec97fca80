"""XPRESS: the X-band radar place-recognition descriptor of the paper (section III).

binarise -> mask the blind zone -> connected components (8-connectivity) -> drop small clusters ->
one ellipse per cluster from its pixel moments -> draw the ellipse outlines (I_cart, the
"elliptical scan shaping") -> polar transform about the own ship -> V_ESS = sum over azimuth per
range bin (rotation invariant), plus the cluster count l_F used as the retrieval prefilter.

Ellipses are in image coordinates: x = column, y = row (pointing down), theta measured from +x
towards +y, i.e. the angle ``cv2.ellipse`` takes; a, b are the semi-axes (a = 2 sqrt(lambda_1)).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from ..radar.polar import cartesian_to_polar, range_mask
from ..types import RadarFrame
from .base import Match, PlaceRecognizer, l2_normalize
from .config import PlaceRecognitionConfig, XpressConfig
from .database import ClusterCountIndex


@dataclass
class XpressDescriptor:
    """V_ESS, the cluster count and the ellipses of one frame."""

    histogram: np.ndarray
    """(N,) float32 V_ESS: ellipse-outline intensity summed over azimuth per range bin."""
    cluster_count: int
    """l_F: clusters kept after the size filter."""
    ellipses: np.ndarray
    """(l_F, 5) float64 rows (xc, yc, a, b, theta) in pixels / radians (image coordinates)."""


def binarize(image: np.ndarray, threshold: int, blind_radius_px: float = 0.0) -> np.ndarray:
    """uint8 mask (0/1) of pixels >= threshold, with the disc of radius blind_radius_px zeroed."""
    image = np.asarray(image)
    if image.ndim != 2:
        raise ValueError(f"radar images must be single-channel 2-D, got shape {image.shape}")
    if image.dtype != np.uint8:
        image = np.clip(image, 0, 255).astype(np.uint8)
    if threshold <= 0:
        binary = np.ones(image.shape, np.uint8)
    else:
        _, binary = cv2.threshold(image, threshold - 1, 1, cv2.THRESH_BINARY)
    if blind_radius_px > 0:
        binary = cv2.bitwise_and(binary, _outside_disc(image.shape[0], float(blind_radius_px)))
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


def range_histogram(shaped: np.ndarray, descriptor_size: int, n_azimuth: int) -> np.ndarray:
    """V_ESS: polar transform of I_cart about the image centre, summed over azimuth, N range bins.

    The range axis covers [0, size/2] pixels (the inscribed circle), split into N equal bins.
    """
    size = shaped.shape[0]
    per_bin = int(np.ceil((size / 2.0) / descriptor_size))
    polar = cartesian_to_polar(shaped, 1.0, n_azimuth=n_azimuth, n_range=per_bin * descriptor_size,
                               max_range_m=size / 2.0)
    profile = polar.sum(axis=0, dtype=np.float64)
    return profile.reshape(descriptor_size, per_bin).sum(axis=1).astype(np.float32) / 255.0


def xpress_descriptor(image: np.ndarray, config: XpressConfig | None = None,
                      blind_radius_px: float = 0.0) -> XpressDescriptor:
    """The XPRESS descriptor of a heading-up Cartesian radar image (own ship at the centre)."""
    cfg = config or XpressConfig()
    image = np.asarray(image)
    if image.ndim != 2 or image.shape[0] != image.shape[1]:
        raise ValueError(f"radar images must be square and single-channel, got shape {image.shape}")
    binary = binarize(image, cfg.binary_threshold, blind_radius_px if cfg.mask_blind_zone else 0.0)
    ellipses = cluster_ellipses(binary, cfg.min_cluster_size_px)
    shaped = draw_ellipses(ellipses, image.shape[0], cfg.ellipse_thickness_px)
    hist = range_histogram(shaped, cfg.descriptor_size, cfg.n_azimuth)
    return XpressDescriptor(hist, int(len(ellipses)), ellipses)


def blind_radius_px(frame: RadarFrame) -> float:
    """The blind zone of a frame's radar in pixels."""
    return float(frame.settings.min_range_m / frame.settings.resolution_m)


class XpressRecognizer(PlaceRecognizer):
    """XPRESS database: cluster-count prefilter |l_F - l_Q| <= p, nearest V_ESS, cosine score."""

    name = "xpress"

    def __init__(self, config: PlaceRecognitionConfig | XpressConfig | None = None):
        if isinstance(config, PlaceRecognitionConfig):
            config = config.xpress
        self.config = config or XpressConfig()
        self.index = ClusterCountIndex(self.config.cluster_count_tolerance, self.config.brute_force_max,
                                       self.config.rebuild_fraction)

    def describe(self, frame: RadarFrame) -> XpressDescriptor:
        return xpress_descriptor(frame.image, self.config, blind_radius_px(frame))

    def add(self, frame_id: int, descriptor: XpressDescriptor) -> None:
        self.index.add(frame_id, descriptor.cluster_count, l2_normalize(descriptor.histogram))

    def query(self, descriptor: XpressDescriptor, k: int = 1, max_id: int | None = None) -> list[Match]:
        ids, scores = self.index.query(l2_normalize(descriptor.histogram), descriptor.cluster_count, k, max_id)
        return [Match(int(i), float(s), None) for i, s in zip(ids, scores)]

    def __len__(self) -> int:
        return len(self.index)
