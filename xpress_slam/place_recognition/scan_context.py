"""Radar Scan Context (Kim et al. 2020) and its ring key, the paper's "RingKey" baseline.

The polar image is averaged down to n_sectors (azimuth) x n_rings (range). The ring key (mean of
each ring over azimuth) is rotation invariant and gives the candidates; the full distance is one
minus the mean cosine similarity of matching sectors, minimised over circular sector shifts, and
the best shift is the relative yaw. (Our polar images are (azimuth, range), so a Scan Context
"column" is a row here.)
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
class ScanContextParameters:
    """Radar Scan Context (Kim et al. 2020) and its ring key: the radar variant's values."""

    n_rings: int = 40
    """Range bins of the resized polar image (the radar variant: 40)."""
    n_sectors: int = 120
    """Azimuth bins (the radar variant: 120); yaw resolution 360 / n_sectors deg."""
    n_candidates: int = 10
    """Ring-key nearest neighbours re-ranked by the full column-shift distance."""
    mask_blind_zone: bool = True
    """Zero everything inside the radar's minimum range first."""


SCAN_CONTEXT = ScanContextParameters()
"""The values every run uses (the published ones; not settings)."""


@dataclass
class ScanContextDescriptor:
    context: np.ndarray
    """(n_sectors, n_rings) float32: mean intensity per sector and ring."""
    ring_key: np.ndarray
    """(n_rings,) float32: mean of each ring over the sectors (rotation invariant)."""


def scan_context(polar: np.ndarray, n_sectors: int, n_rings: int) -> np.ndarray:
    """Area-average a polar image (n_azimuth, n_range) to (n_sectors, n_rings)."""
    return cv2.resize(np.asarray(polar, np.float32), (n_rings, n_sectors), interpolation=cv2.INTER_AREA)


def _sector_spectrum(context: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """FFTs along azimuth of the unit sector vectors and of their non-empty indicator."""
    unit = l2_normalize(context, axis=1)
    nonzero = (np.linalg.norm(context, axis=1) > 0).astype(np.float32)
    return np.fft.rfft(unit, axis=0), np.fft.rfft(nonzero)


def shift_similarity(spec_q: tuple[np.ndarray, np.ndarray], spec_d: tuple[np.ndarray, np.ndarray],
                     n_sectors: int) -> np.ndarray:
    """Mean cosine of matching non-empty sectors for every circular shift s (query_i vs db_{i-s})."""
    cross = np.fft.irfft(np.sum(spec_q[0] * np.conj(spec_d[0]), axis=1), n=n_sectors)
    effective = np.fft.irfft(spec_q[1] * np.conj(spec_d[1]), n=n_sectors)
    return cross / np.maximum(np.round(effective), 1.0)


class RingKeyRecognizer(PlaceRecognizer):
    """The ring key alone as the descriptor, Euclidean distance (score = -distance)."""

    name = "ringkey"
    # min_score: -inf (scores are minus a distance in intensity units: every match is verified)

    def __init__(self, config: PlaceRecognitionConfig | None = None,
                 parameters: ScanContextParameters = SCAN_CONTEXT):
        self.config = parameters
        self._store = VectorDatabase()

    def describe(self, frame: RadarFrame) -> ScanContextDescriptor:
        c = self.config
        polar, _ = frame_polar(frame, c.n_sectors * 6, max_range_m=frame_range_m(frame),
                               mask_blind_zone=c.mask_blind_zone)
        polar = polar.astype(np.float32)
        context = scan_context(polar, c.n_sectors, c.n_rings)
        return ScanContextDescriptor(context, context.mean(axis=0))

    def add(self, frame_id: int, descriptor: ScanContextDescriptor) -> None:
        self._store.add(frame_id, descriptor.ring_key)

    def query(self, descriptor: ScanContextDescriptor, k: int = 1, max_id: int | None = None) -> list[Match]:
        ids, dist = self._store.l2_top_k(descriptor.ring_key, k, max_id)
        return [Match(int(i), -float(d), None) for i, d in zip(ids, dist)]

    def __len__(self) -> int:
        return len(self._store)


class ScanContextRecognizer(RingKeyRecognizer):
    """Ring-key candidates re-ranked by the full Scan Context distance; gives the relative yaw."""

    name = "scancontext"
    gives_yaw = True
    min_score = -1.0
    """A mean cosine: the lowest possible, every match is verified."""

    def __init__(self, config: PlaceRecognitionConfig | None = None,
                 parameters: ScanContextParameters = SCAN_CONTEXT):
        super().__init__(config, parameters)
        self._spectra: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def add(self, frame_id: int, descriptor: ScanContextDescriptor) -> None:
        super().add(frame_id, descriptor)
        self._spectra[int(frame_id)] = _sector_spectrum(descriptor.context)

    def query(self, descriptor: ScanContextDescriptor, k: int = 1, max_id: int | None = None) -> list[Match]:
        n = descriptor.context.shape[0]
        ids, _ = self._store.l2_top_k(descriptor.ring_key, max(k, self.config.n_candidates), max_id)
        spec_q = _sector_spectrum(descriptor.context)
        found = []
        for i in ids:
            sim = shift_similarity(spec_q, self._spectra[int(i)], n)
            s = int(np.argmax(sim))
            found.append(Match(int(i), float(sim[s]), float(wrap_angle(2.0 * np.pi * s / n))))
        found.sort(key=lambda m: -m.score)
        return found[:k]
