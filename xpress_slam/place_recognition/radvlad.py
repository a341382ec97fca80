"""RadVLAD and FFT-RadVLAD (Gadd and Newman 2024): VLAD over the azimuth rows of the polar scan.

Each azimuth row (blind zone zeroed, resized to n_range values; for FFT-RadVLAD the magnitude of
its FFT along range) is L2-normalised and is one local descriptor. A k-means vocabulary fitted on
the reference session turns a frame's rows into the VLAD: per cluster the sum of residuals to its
centre, signed square root, global L2 normalisation; retrieval is Euclidean nearest neighbour
(score = cosine, the same order on unit vectors).

The vocabulary comes from one of two places. ``fit(descriptors)`` of a reference session fixes it
(the place-recognition evaluation). Without, the database fits it on its own frames as it grows (SLAM,
multi-session): once it holds ``RADVLAD.fit_min_frames`` frames, again after each growth by
``refit_growth``, up to ``refit_max_frames``; every stored VLAD is then recomputed from the frame's kept rows, and a
query before the first fit returns no match.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Iterable

import cv2
import numpy as np

from ..radar.polar import frame_polar, frame_range_m
from ..types import RadarFrame
from .base import Match, NotFittedError, PlaceRecognizer, VectorDatabase, l2_normalize

N_AZIMUTH = 360
"""Azimuth rows of the polar scan; each row is one local descriptor."""
MAX_TRAINING_ROWS = 50_000
"""The k-means vocabulary is fitted on at most this many rows (a seeded draw)."""
KMEANS_ITERATIONS = 30
"""k-means iterations of the vocabulary fit."""
SEED = 0
"""Seed of the training-row draw and of k-means (the same vocabulary every run)."""
VOCABULARY_STRIDE = 5
"""pr-eval fits the vocabulary on every n-th frame of the database sequence."""


@dataclass(frozen=True)
class RadVladSettings:
    """The sizes of RadVLAD's descriptor and vocabulary, and when a database without a reference session
    fits its own vocabulary."""

    n_range: int = 512
    """Each azimuth row is resized to this many range values (the paper's 512)."""
    n_clusters: int = 64
    """k-means vocabulary size (the paper's 64); the VLAD has n_clusters x n_range values."""
    fit_min_frames: int = 10
    """No reference session (SLAM, multi-session): the vocabulary is fitted at this many frames (10 keyframes
    are the 50-frame recent window at the default keyframe spacing; a query before the first fit returns no
    match) ..."""
    refit_growth: float = 2.0
    """... and again each time the database grows by this factor ..."""
    refit_max_frames: int = 160
    """... up to this many frames; then the vocabulary stays. Until then every frame's rows (N_AZIMUTH x
    n_range floats) are kept to recompute its VLAD with the new vocabulary."""


RADVLAD = RadVladSettings()
"""The paper's sizes; a ``RadVladRecognizer`` made without settings uses these."""


log = logging.getLogger(__name__)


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
    """RadVLAD (``use_fft=False``) or FFT-RadVLAD (``use_fft=True``); see the module docstring for its
    vocabulary."""

    needs_fit = True
    min_score = -1.0
    """A cosine: the lowest possible, every match is verified."""

    def __init__(self, settings: RadVladSettings | None = None, use_fft: bool = False):
        self.config = settings or RADVLAD
        self.use_fft = bool(use_fft)
        self.name = "fft-radvlad" if use_fft else "radvlad"
        self.centres: np.ndarray | None = None
        self._db = VectorDatabase()
        self._kept: list[tuple[int, np.ndarray]] | None = []
        """(frame id, rows) of every frame added, while the database may still refit its vocabulary."""
        self._next_fit = self.config.fit_min_frames

    def describe(self, frame: RadarFrame) -> RadVladDescriptor:
        polar, _ = frame_polar(frame, N_AZIMUTH, max_range_m=frame_range_m(frame),
                               mask_blind_zone=True)
        polar = polar.astype(np.float32)
        return RadVladDescriptor(local_rows(polar, self.config.n_range, self.use_fft))

    def fit(self, descriptors: Iterable[RadVladDescriptor]) -> None:
        """Fix the vocabulary: fitted on (a seeded subsample of) the rows of the reference descriptors."""
        if self._kept is None and len(self._db):
            raise ValueError(f"{self.name}: fit the vocabulary before adding frames (their rows are gone)")
        self._fit_rows(np.concatenate([d.rows for d in descriptors]))
        self._reindex()
        self._kept = None

    def _fit_rows(self, rows: np.ndarray) -> None:
        rng = np.random.default_rng(SEED)
        if len(rows) > MAX_TRAINING_ROWS:
            rows = rows[rng.choice(len(rows), MAX_TRAINING_ROWS, replace=False)]
        self.centres = fit_vocabulary(rows, self.config.n_clusters, KMEANS_ITERATIONS,
                                      SEED)

    def _reindex(self) -> None:
        """The database's VLADs recomputed with the current vocabulary from the kept rows."""
        self._db = VectorDatabase()
        for frame_id, rows in self._kept or []:
            self._db.add(frame_id, vlad(rows, self.centres))

    def _grow(self) -> None:
        """Fit the vocabulary on the database's own frames when it has grown enough (see the module)."""
        c, n = self.config, len(self._kept)
        if n < self._next_fit or n * N_AZIMUTH < c.n_clusters:
            return
        self._fit_rows(np.concatenate([rows for _, rows in self._kept]))
        self._reindex()
        log.info("%s: vocabulary fitted on the %d frames of the database", self.name, n)
        self._next_fit = max(n + 1, int(np.ceil(n * c.refit_growth)))
        if self._next_fit > c.refit_max_frames:
            self._kept = None

    def global_descriptor(self, descriptor: RadVladDescriptor) -> np.ndarray:
        if self.centres is None:
            raise NotFittedError(f"{self.name} has no vocabulary yet: fit(descriptors) of a reference session, "
                                 f"or add {self.config.fit_min_frames} frames")
        return vlad(descriptor.rows, self.centres)

    def add(self, frame_id: int, descriptor: RadVladDescriptor) -> None:
        if self._kept is None:
            self._db.add(frame_id, self.global_descriptor(descriptor))
            return
        self._kept.append((int(frame_id), descriptor.rows))
        if self.centres is not None:
            self._db.add(frame_id, vlad(descriptor.rows, self.centres))
        self._grow()

    def query(self, descriptor: RadVladDescriptor, k: int = 1, max_id: int | None = None) -> list[Match]:
        if self.centres is None:
            return []
        ids, scores = self._db.cosine_top_k(self.global_descriptor(descriptor), k, max_id)
        return [Match(int(i), float(s), None) for i, s in zip(ids, scores)]

    def __len__(self) -> int:
        return len(self._kept) if self._kept is not None else len(self._db)
