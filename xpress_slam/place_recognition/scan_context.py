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
from ..types import RadarFrame
from .base import Match, PlaceRecognizer, l2_normalize, top_k
from .config import PlaceRecognitionConfig, ScanContextConfig
from .polar_input import frame_polar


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


def scan_context_similarity(q: ScanContextDescriptor, d: ScanContextDescriptor) -> tuple[float, float]:
    """(1 - Scan Context distance, yaw of q relative to d in radians)."""
    n = q.context.shape[0]
    sim = shift_similarity(_sector_spectrum(q.context), _sector_spectrum(d.context), n)
    s = int(np.argmax(sim))
    return float(sim[s]), float(wrap_angle(2.0 * np.pi * s / n))


class _RingKeyStore:
    """Ring keys in append order; brute-force L2 nearest neighbours with an id bound."""

    def __init__(self) -> None:
        self.ids: list[int] = []
        self._keys: list[np.ndarray] = []
        self._mat: np.ndarray | None = None
        self._ids_arr = np.zeros(0, np.int64)

    def add(self, frame_id: int, key: np.ndarray) -> None:
        self.ids.append(int(frame_id))
        self._keys.append(np.asarray(key, np.float64))
        self._mat = None

    def _arrays(self) -> tuple[np.ndarray, np.ndarray]:
        if self._mat is None:
            self._mat = np.stack(self._keys) if self._keys else np.zeros((0, 1))
            self._ids_arr = np.asarray(self.ids, np.int64)
            self._sq = np.sum(self._mat ** 2, axis=1)
        return self._mat, self._ids_arr

    def nearest(self, key: np.ndarray, k: int, max_id: int | None) -> tuple[np.ndarray, np.ndarray]:
        """(rows, L2 distances) of the k nearest keys among ids <= max_id."""
        mat, ids = self._arrays()
        if len(ids) == 0:
            return np.zeros(0, np.int64), np.zeros(0)
        key = np.asarray(key, np.float64)
        d2 = self._sq - 2.0 * (mat @ key) + key @ key
        if max_id is not None:
            d2 = np.where(ids <= max_id, d2, np.inf)
        rows = top_k(-d2, k)
        rows = rows[np.isfinite(d2[rows])]
        return rows, np.sqrt(np.maximum(d2[rows], 0.0))


class RingKeyRecognizer(PlaceRecognizer):
    """The ring key alone as the descriptor, Euclidean distance (score = -distance)."""

    name = "ringkey"

    def __init__(self, config: PlaceRecognitionConfig | ScanContextConfig | None = None):
        if isinstance(config, PlaceRecognitionConfig):
            config = config.scan_context
        self.config = config or ScanContextConfig()
        self._store = _RingKeyStore()

    def describe(self, frame: RadarFrame) -> ScanContextDescriptor:
        c = self.config
        polar, _ = frame_polar(frame, c.n_sectors * 6, c.mask_blind_zone)
        context = scan_context(polar, c.n_sectors, c.n_rings)
        return ScanContextDescriptor(context, context.mean(axis=0))

    def add(self, frame_id: int, descriptor: ScanContextDescriptor) -> None:
        self._store.add(frame_id, descriptor.ring_key)

    def query(self, descriptor: ScanContextDescriptor, k: int = 1, max_id: int | None = None) -> list[Match]:
        rows, dist = self._store.nearest(descriptor.ring_key, k, max_id)
        return [Match(self._store.ids[r], -float(d), None) for r, d in zip(rows, dist)]

    def __len__(self) -> int:
        return len(self._store.ids)


class ScanContextRecognizer(RingKeyRecognizer):
    """Ring-key candidates re-ranked by the full Scan Context distance; gives the relative yaw."""

    name = "scancontext"
    gives_yaw = True

    def __init__(self, config: PlaceRecognitionConfig | ScanContextConfig | None = None):
        super().__init__(config)
        self._spectra: list[tuple[np.ndarray, np.ndarray]] = []

    def add(self, frame_id: int, descriptor: ScanContextDescriptor) -> None:
        super().add(frame_id, descriptor)
        self._spectra.append(_sector_spectrum(descriptor.context))

    def query(self, descriptor: ScanContextDescriptor, k: int = 1, max_id: int | None = None) -> list[Match]:
        n = descriptor.context.shape[0]
        rows, _ = self._store.nearest(descriptor.ring_key, max(k, self.config.n_candidates), max_id)
        spec_q = _sector_spectrum(descriptor.context)
        found = []
        for r in rows:
            sim = shift_similarity(spec_q, self._spectra[r], n)
            s = int(np.argmax(sim))
            found.append(Match(self._store.ids[r], float(sim[s]), float(wrap_angle(2.0 * np.pi * s / n))))
        found.sort(key=lambda m: -m.score)
        return found[:k]
