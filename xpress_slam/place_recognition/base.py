"""The interface every place-recognition method offers: describe a frame, add it, query the database.

Scores are "higher = more similar" for every method, so one threshold sweep evaluates them all;
their scales differ (a cosine, or minus a distance), so each method carries its own default threshold
for the loop-closure stage (``min_score``). Frame ids are integers given by the caller (usually the frame index); ``query(..., max_id=m)``
only considers database frames with id <= m, which is how callers exclude the recent window.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..errors import XpressSlamError
from ..types import RadarFrame


@dataclass(frozen=True)
class Match:
    """One retrieved database frame."""

    frame_id: int
    score: float
    """Similarity, higher = more similar (cosine for XPRESS)."""
    yaw_rad: float | None = None
    """Yaw of the query relative to the matched frame (CCW positive, the ``radar.rotation``
    convention), where the method estimates one; else None."""


class NotFittedError(XpressSlamError):
    """A vocabulary method's global descriptor was asked for before it had a vocabulary."""


class PlaceRecognizer(ABC):
    """Incremental place-recognition database of one method."""

    name: str = "base"
    needs_fit: bool = False
    """True for a method that learns a vocabulary (RadVLAD): ``fit(descriptors)`` of a reference session
    fixes it; without, the method fits it on its own database as that grows."""
    gives_yaw: bool = False
    min_score: float = -math.inf
    """This method's default threshold of the loop-closure stage (``backend.candidates.min_score``,
    for intra- and inter-session matches: None = this): a match scoring lower is not verified. The defaults
    let every match through to the geometric verification, which decides."""

    def threshold(self, min_score: float | None = None) -> float:
        """The threshold to apply: ``min_score`` when given, else this method's default."""
        return self.min_score if min_score is None else float(min_score)

    @abstractmethod
    def describe(self, frame: RadarFrame) -> Any:
        """The descriptor of one radar frame (pure: no database change)."""

    def fit(self, descriptors: Sequence[Any]) -> None:
        """Learn whatever the method needs from training descriptors (no-op for most methods)."""

    @abstractmethod
    def add(self, frame_id: int, descriptor: Any) -> None:
        """Insert a described frame into the database."""

    @abstractmethod
    def query(self, descriptor: Any, k: int = 1, max_id: int | None = None) -> list[Match]:
        """The k best database frames (ids <= max_id), best first."""

    @abstractmethod
    def __len__(self) -> int: ...


def top_k(scores: np.ndarray, k: int) -> np.ndarray:
    """Indices of the k largest scores, largest first (ties: lower index first)."""
    n = len(scores)
    if n == 0 or k <= 0:
        return np.zeros(0, np.int64)
    if k < n:
        part = np.argpartition(-scores, k - 1)[:k]
    else:
        part = np.arange(n)
    order = np.lexsort((part, -scores[part]))
    return part[order]


def dot_rows(mat: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """mat @ vec without BLAS threads: einsum's single-threaded loop is several times faster than
    a threaded BLAS matrix-vector product for one query on a busy machine (see benchmarks/)."""
    return np.einsum("ij,j->i", mat, vec)


def l2_normalize(v: np.ndarray, axis: int = -1) -> np.ndarray:
    """v / ||v|| along axis; zero vectors stay zero."""
    v = np.asarray(v, np.float32)
    n = np.linalg.norm(v, axis=axis, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


class VectorDatabase:
    """Ids and L2-normalised vectors in append order; brute-force cosine top-k with an id bound.

    Used by the baselines (their candidate sets are the whole database); XPRESS has its own
    cluster-count index (``database.ClusterCountIndex``).
    """

    def __init__(self, dim: int | None = None):
        self._ids = np.zeros(0, np.int64)
        self._vecs: np.ndarray | None = None
        self._n = 0
        self._sorted = True

    def __len__(self) -> int:
        return self._n

    def add(self, frame_id: int, vec: np.ndarray) -> None:
        vec = np.asarray(vec, np.float32).ravel()
        if self._vecs is None:
            self._vecs = np.zeros((16, vec.size), np.float32)
            self._ids = np.zeros(16, np.int64)
        if vec.size != self._vecs.shape[1]:
            raise ValueError(f"descriptor length {vec.size} != database length {self._vecs.shape[1]}")
        if self._n == len(self._ids):
            self._vecs = np.concatenate([self._vecs, np.zeros_like(self._vecs)])
            self._ids = np.concatenate([self._ids, np.zeros_like(self._ids)])
        if self._n and frame_id < self._ids[self._n - 1]:
            self._sorted = False
        self._vecs[self._n] = vec
        self._ids[self._n] = frame_id
        self._n += 1

    @property
    def ids(self) -> np.ndarray:
        return self._ids[: self._n]

    @property
    def vectors(self) -> np.ndarray:
        if self._vecs is None:
            return np.zeros((0, 0), np.float32)
        return self._vecs[: self._n]

    def eligible(self, max_id: int | None) -> np.ndarray | slice:
        """Rows with id <= max_id (a slice when ids were added in order)."""
        if max_id is None:
            return slice(0, self._n)
        if self._sorted:
            return slice(0, int(np.searchsorted(self.ids, max_id, side="right")))
        return np.flatnonzero(self.ids <= max_id)

    def _candidates(self, max_id: int | None) -> tuple[np.ndarray, np.ndarray]:
        """(vectors, ids) of the stored entries with id <= max_id (all when max_id is None)."""
        if self._n == 0:
            return np.zeros((0, 0), np.float32), np.zeros(0, np.int64)
        rows = self.eligible(max_id)
        return self.vectors[rows], self.ids[rows]

    def l2_top_k(self, vec: np.ndarray, k: int, max_id: int | None) -> tuple[np.ndarray, np.ndarray]:
        """(ids, Euclidean distances) of the k nearest vectors among ids <= max_id, nearest first."""
        vecs, ids = self._candidates(max_id)
        if len(ids) == 0:
            return ids, np.zeros(0)
        diff = vecs - np.asarray(vec, np.float32).ravel()[None, :]
        d2 = np.einsum("ij,ij->i", diff, diff)
        best = top_k(-d2, k)
        return ids[best], np.sqrt(d2[best].astype(float))

    def cosine_top_k(self, vec: np.ndarray, k: int, max_id: int | None) -> tuple[np.ndarray, np.ndarray]:
        """(ids, scores) of the k highest dot products with vec among ids <= max_id."""
        vecs, ids = self._candidates(max_id)
        if len(ids) == 0:
            return ids, np.zeros(0)
        scores = dot_rows(vecs, np.asarray(vec, np.float32).ravel())
        best = top_k(scores, k)
        return ids[best], scores[best].astype(float)
