"""ReFeree (Kim et al. 2024): place recognition from the radar's free space.

A cell-averaging CFAR along range turns the polar image into detections; a cell is free when it
holds no detection. R-ReFeree (retrieval, rotation invariant): per range bin the number of free
azimuths, summed over windows of consecutive range bins and divided by the window's cell count,
compared by Euclidean distance (score = -distance). A-ReFeree (heading): per azimuth sector the
fraction of free cells inside the farthest detection of each azimuth; the relative yaw is the
circular sector shift of best cosine similarity. The blind zone is left out of both (it is free in
every frame and would only add a constant).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..geometry import wrap_angle
from ..radar.polar import frame_polar, frame_range_m
from ..types import RadarFrame
from .base import Match, PlaceRecognizer, VectorDatabase, l2_normalize
from .config import PlaceRecognitionConfig


@dataclass(frozen=True)
class RefereeParameters:
    """ReFeree (Kim et al. 2024): free space counted per range (R-ReFeree) and per sector (A-ReFeree)."""

    n_azimuth: int = 360
    """Azimuth rows of the polar image the detector runs on."""
    detection_threshold: int = 128
    """Absolute intensity floor of a detection."""
    cfar_window_px: int = 32
    """CA-CFAR along range: training window (bins) of the local mean."""
    cfar_factor: float = 2.0
    """A cell is a detection above this x the local mean (and the threshold)."""
    n_range_windows: int = 42
    """R-ReFeree length: free-azimuth counts summed over this many range windows."""
    n_sectors: int = 45
    """A-ReFeree sectors (40-50 in the paper); yaw resolution 360 / n_sectors deg."""
    mask_blind_zone: bool = True
    """Zero everything inside the radar's minimum range first."""


REFEREE = RefereeParameters()
"""The values every run uses (the published ones; not settings)."""


@dataclass
class RefereeDescriptor:
    range_free: np.ndarray
    """(n_range_windows,) R-ReFeree: fraction of free cells per range window."""
    sector_free: np.ndarray
    """(n_sectors,) A-ReFeree: fraction of free cells inside the farthest detection, per sector."""


def cfar_detections(polar: np.ndarray, window_px: int, factor: float, threshold: float) -> np.ndarray:
    """Boolean detections: cell > factor x local mean along range, and >= threshold."""
    p = np.asarray(polar, np.float32)
    local = cv2.blur(p, (int(window_px), 1), borderType=cv2.BORDER_REFLECT)
    return (p >= threshold) & (p > factor * local)


def referee_vectors(detections: np.ndarray, first_bin: int, n_range_windows: int,
                    n_sectors: int) -> tuple[np.ndarray, np.ndarray]:
    """(R-ReFeree, A-ReFeree) of a boolean polar detection map (n_azimuth, n_range)."""
    det = detections[:, first_bin:]
    n_az, n_r = det.shape
    free_per_bin = (n_az - det.sum(axis=0)).astype(np.float64)
    edges = np.linspace(0, n_r, n_range_windows + 1).round().astype(int)
    widths = np.maximum(np.diff(edges), 1)
    r_free = np.add.reduceat(free_per_bin, np.minimum(edges[:-1], n_r - 1)) / (widths * n_az)
    r_free[np.diff(edges) == 0] = 0.0
    # farthest detection per azimuth (-1 = none): the cells up to it count
    any_det = det.any(axis=1)
    farthest = np.where(any_det, n_r - 1 - np.argmax(det[:, ::-1], axis=1), -1)
    inside = farthest + 1
    occupied = det.sum(axis=1)
    az_edges = np.linspace(0, n_az, n_sectors + 1).round().astype(int)
    starts = np.minimum(az_edges[:-1], n_az - 1)
    inside_s = np.add.reduceat(inside, starts).astype(np.float64)
    free_s = np.add.reduceat(inside - occupied, starts).astype(np.float64)
    a_free = np.where(inside_s > 0, free_s / np.maximum(inside_s, 1), 0.0)
    return r_free.astype(np.float32), a_free.astype(np.float32)


def sector_shift_yaw(q: np.ndarray, d: np.ndarray) -> tuple[float, float]:
    """(best cosine, yaw of q relative to d) over circular shifts q_i ~ d_(i-s)."""
    n = len(q)
    qn, dn = l2_normalize(q), l2_normalize(d)
    corr = np.fft.irfft(np.fft.rfft(qn) * np.conj(np.fft.rfft(dn)), n=n)
    s = int(np.argmax(corr))
    return float(corr[s]), float(wrap_angle(2.0 * np.pi * s / n))


class RefereeRecognizer(PlaceRecognizer):
    """R-ReFeree retrieval (score = -L2 distance) with A-ReFeree yaw of each match."""

    name = "referee"
    gives_yaw = True
    # min_score: -inf (scores are minus a distance of free-space fractions: every match is verified)

    def __init__(self, config: PlaceRecognitionConfig | None = None, parameters: RefereeParameters = REFEREE):
        self.config = parameters
        self._db = VectorDatabase()
        self._a: dict[int, np.ndarray] = {}

    def describe(self, frame: RadarFrame) -> RefereeDescriptor:
        c = self.config
        polar, first = frame_polar(frame, c.n_azimuth, max_range_m=frame_range_m(frame),
                                   mask_blind_zone=c.mask_blind_zone)
        polar = polar.astype(np.float32)
        det = cfar_detections(polar, c.cfar_window_px, c.cfar_factor, c.detection_threshold)
        r, a = referee_vectors(det, first, c.n_range_windows, c.n_sectors)
        return RefereeDescriptor(r, a)

    def add(self, frame_id: int, descriptor: RefereeDescriptor) -> None:
        self._db.add(frame_id, descriptor.range_free)
        self._a[int(frame_id)] = descriptor.sector_free

    def query(self, descriptor: RefereeDescriptor, k: int = 1, max_id: int | None = None) -> list[Match]:
        ids, dist = self._db.l2_top_k(descriptor.range_free, k, max_id)
        out = []
        for i, d in zip(ids, dist):
            _, yaw = sector_shift_yaw(descriptor.sector_free, self._a[int(i)])
            out.append(Match(int(i), -float(d), yaw))
        return out

    def __len__(self) -> int:
        return len(self._db)
