"""RadVLAD and FFT-RadVLAD (Gadd and Newman 2024): VLAD over the azimuth rows of the polar scan.

Each azimuth row (blind zone zeroed, resized to n_range values; for FFT-RadVLAD the magnitude of
its FFT along range) is L2-normalised and is one local descriptor. A k-means vocabulary fitted on
the reference session turns a frame's rows into the VLAD: per cluster the sum of residuals to its
centre, signed square root, global L2 normalisation; retrieval is Euclidean nearest neighbour
(score = cosine, the same order on unit vectors).

Not incremental: call ``fit(descriptors)`` with descriptors of the reference session before the
first ``add`` or ``query`` (``describe`` works without it; it returns the local rows).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import cv2
import numpy as np

from ..radar.polar import frame_polar, frame_range_m
from ..types import RadarFrame
from .base import Match, NotFittedError, PlaceRecognizer, VectorDatabase, l2_normalize
from .config import PlaceRecognitionConfig, RadVladConfig


@dataclass
class RadVladDescriptor:
    rows: np.ndarray
    """(n_azimuth, n_range) float32 unit local descriptors; the VLAD needs the vocabulary."""


def local_rows(polar: np.ndarray, n_range: int, use_fft: bool) -> np.ndarray:
    """The local descriptors of a polar scan (blind zone already zeroed)."""
    rows = cv2.resize(np.asarray(polar, np.float32), (n_range, polar.shape[0]), interpolation=cv2.INTER_AREA)
    if use_fft:
        rows = np.abs(np.fft.fft(rows, axis=1)).astype(np.float32)
    return l2_normalize(rows, axis=1)


def fit_vocabulary(rows: np.ndarray, n_clusters: int, iterations: int, seed: int) -> np.ndarray:
    """(n_clusters, dim) k-means centres (k-means++ start, seeded)."""
    rows = np.ascontiguousarray(rows, np.float32)
    if len(rows) < n_clusters:
        raise ValueError(f"k-means needs at least {n_clusters} rows, got {len(rows)}")
    cv2.setRNGSeed(int(seed))
    criteria = (cv2.TERM_CRITERIA_MAX_ITER + cv2.TERM_CRITERIA_EPS, int(iterations), 1e-4)
    _, _, centres = cv2.kmeans(rows, int(n_clusters), None, criteria, 1, cv2.KMEANS_PP_CENTERS)
    return centres.astype(np.float32)


def vlad(rows: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Flattened VLAD of local rows: residual sums per nearest centre, signed sqrt, global L2."""
    d2 = (np.sum(centres ** 2, axis=1)[None, :] - 2.0 * rows @ centres.T)
    assign = np.argmin(d2, axis=1)
    k = len(centres)
    onehot = np.zeros((len(rows), k), np.float32)
    onehot[np.arange(len(rows)), assign] = 1.0
    residual = onehot.T @ rows - onehot.sum(axis=0)[:, None] * centres
    v = np.sign(residual) * np.sqrt(np.abs(residual))
    return l2_normalize(v.ravel())


class RadVladRecognizer(PlaceRecognizer):
    """RadVLAD (``use_fft=False``) or FFT-RadVLAD (``use_fft=True``); needs ``fit`` first."""

    needs_fit = True

    def __init__(self, config: PlaceRecognitionConfig | RadVladConfig | None = None, use_fft: bool = False):
        if isinstance(config, PlaceRecognitionConfig):
            config = config.radvlad
        self.config = config or RadVladConfig()
        self.use_fft = bool(use_fft)
        self.name = "fft-radvlad" if use_fft else "radvlad"
        self.centres: np.ndarray | None = None
        self._db = VectorDatabase()

    def describe(self, frame: RadarFrame) -> RadVladDescriptor:
        polar, _ = frame_polar(frame, self.config.n_azimuth, max_range_m=frame_range_m(frame),
                               mask_blind_zone=True)
        polar = polar.astype(np.float32)
        return RadVladDescriptor(local_rows(polar, self.config.n_range, self.use_fft))

    def fit(self, descriptors: Iterable[RadVladDescriptor]) -> None:
        """Fit the vocabulary on (a seeded subsample of) the rows of the reference descriptors."""
        rows = np.concatenate([d.rows for d in descriptors])
        rng = np.random.default_rng(self.config.seed)
        if len(rows) > self.config.max_training_rows:
            rows = rows[rng.choice(len(rows), self.config.max_training_rows, replace=False)]
        self.centres = fit_vocabulary(rows, self.config.n_clusters, self.config.kmeans_iterations,
                                      self.config.seed)

    def global_descriptor(self, descriptor: RadVladDescriptor) -> np.ndarray:
        if self.centres is None:
            raise NotFittedError(f"{self.name} needs its vocabulary: call fit(descriptors) of the "
                                 "reference session before add/query")
        return vlad(descriptor.rows, self.centres)

    def add(self, frame_id: int, descriptor: RadVladDescriptor) -> None:
        self._db.add(frame_id, self.global_descriptor(descriptor))

    def query(self, descriptor: RadVladDescriptor, k: int = 1, max_id: int | None = None) -> list[Match]:
        ids, scores = self._db.cosine_top_k(self.global_descriptor(descriptor), k, max_id)
        return [Match(int(i), float(s), None) for i, s in zip(ids, scores)]

    def __len__(self) -> int:
        return len(self._db)
