"""The XPRESS retrieval database: frames organised by cluster count, nearest V_ESS by cosine.

Entries live in one array sorted by (cluster_count, frame_id), so the candidates of a query,
|l_F - l_Q| <= p, are one contiguous slice found by binary search - the prefilter never scans the
database. Frames added since the last sort wait in a small tail that is scored directly; the sort
is redone when the tail exceeds a fraction of the index (amortised O(log n) per add). Small
candidate sets are scored by one matrix product; large ones through a KD-tree per cluster count
(L2-normalised vectors: nearest in L2 == highest cosine), built lazily. Both give the exact answer.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .base import dot_rows, top_k


BRUTE_FORCE_MAX = 1 << 20
"""Candidate sets up to this size are scored by one matrix product, larger ones by the per-cluster-count
KD-trees (the same exact answer; 0 forces the trees)."""
REBUILD_FRACTION = 0.1
"""The sorted index is rebuilt when the frames added since exceed this fraction of it."""


class ClusterCountIndex:
    """Incremental (frame_id, cluster_count, unit vector) store with prefiltered top-k cosine queries."""

    def __init__(self, tolerance: int = 10, brute_force_max: int = BRUTE_FORCE_MAX,
                 rebuild_fraction: float = REBUILD_FRACTION,
                 min_tail: int = 256):
        self.tolerance = int(tolerance)
        self.brute_force_max = int(brute_force_max)
        self.rebuild_fraction = float(rebuild_fraction)
        self.min_tail = int(min_tail)
        self._n = 0
        self._ids = np.zeros(0, np.int64)
        self._counts = np.zeros(0, np.int64)
        self._vecs: np.ndarray | None = None
        # sorted part: the first _n_sorted entries, reordered
        self._n_sorted = 0
        self._s_ids = np.zeros(0, np.int64)
        self._s_counts = np.zeros(0, np.int64)
        self._s_vecs = np.zeros((0, 0), np.float32)
        self._trees: dict[int, tuple[int, cKDTree]] = {}

    def __len__(self) -> int:
        return self._n

    def add(self, frame_id: int, cluster_count: int, vector: np.ndarray) -> None:
        """Insert one frame; ``vector`` should be L2-normalised (cosine = dot product)."""
        vec = np.asarray(vector, np.float32).ravel()
        if self._vecs is None:
            self._vecs = np.zeros((64, vec.size), np.float32)
            self._ids = np.zeros(64, np.int64)
            self._counts = np.zeros(64, np.int64)
            self._s_vecs = np.zeros((0, vec.size), np.float32)
        if vec.size != self._vecs.shape[1]:
            raise ValueError(f"descriptor length {vec.size} != database length {self._vecs.shape[1]}")
        if self._n == len(self._ids):
            grow = len(self._ids)
            self._vecs = np.concatenate([self._vecs, np.zeros((grow, vec.size), np.float32)])
            self._ids = np.concatenate([self._ids, np.zeros(grow, np.int64)])
            self._counts = np.concatenate([self._counts, np.zeros(grow, np.int64)])
        self._vecs[self._n] = vec
        self._ids[self._n] = int(frame_id)
        self._counts[self._n] = int(cluster_count)
        self._n += 1

    def max_count_spread(self) -> int:
        """A tolerance that admits every frame whatever the query's count (counts are >= 0)."""
        return int(self._counts[: self._n].max()) + 1 if self._n else 0

    # -- the sorted index ---------------------------------------------------------------------
    def _maybe_rebuild(self) -> None:
        tail = self._n - self._n_sorted
        if tail > max(self.min_tail, self.rebuild_fraction * self._n_sorted):
            self.rebuild()

    def rebuild(self) -> None:
        """Sort everything added so far by (cluster_count, frame_id); drops the KD-trees."""
        n = self._n
        order = np.lexsort((self._ids[:n], self._counts[:n]))
        self._s_ids = self._ids[:n][order]
        self._s_counts = self._counts[:n][order]
        self._s_vecs = self._vecs[:n][order] if self._vecs is not None else np.zeros((0, 0), np.float32)
        self._n_sorted = n
        self._trees = {}

    def _slice(self, cluster_count: int, tolerance: int) -> tuple[int, int]:
        lo = int(np.searchsorted(self._s_counts, cluster_count - tolerance, side="left"))
        hi = int(np.searchsorted(self._s_counts, cluster_count + tolerance, side="right"))
        return lo, hi

    def candidates(self, cluster_count: int, max_id: int | None = None,
                   tolerance: int | None = None) -> np.ndarray:
        """Ids of the frames with |l_F - l_Q| <= p (and id <= max_id), sorted."""
        p = self.tolerance if tolerance is None else int(tolerance)
        self._maybe_rebuild()
        lo, hi = self._slice(cluster_count, p)
        ids = [self._s_ids[lo:hi]]
        t = slice(self._n_sorted, self._n)
        tail_ok = np.abs(self._counts[t] - cluster_count) <= p
        ids.append(self._ids[t][tail_ok])
        out = np.concatenate(ids)
        if max_id is not None:
            out = out[out <= max_id]
        return np.sort(out)

    def _tree(self, count: int, start: int, end: int) -> cKDTree:
        cached = self._trees.get(count)
        if cached is None or cached[0] != start:
            cached = (start, cKDTree(self._s_vecs[start:end]))
            self._trees[count] = cached
        return cached[1]

    def _kdtree_top_k(self, q: np.ndarray, lo: int, hi: int, k: int, max_id: int | None
                      ) -> tuple[np.ndarray, np.ndarray]:
        """Top-k over sorted rows lo:hi via one KD-tree per cluster count (exact)."""
        counts = self._s_counts[lo:hi]
        starts = lo + np.flatnonzero(np.r_[True, counts[1:] != counts[:-1]])
        ends = np.r_[starts[1:], hi]
        rows_all = []
        for s, e in zip(starts, ends):
            size = int(e - s)
            tree = self._tree(int(self._s_counts[s]), int(s), int(e))
            kk = min(k, size)
            while True:
                _, idx = tree.query(q, k=kk)
                idx = np.atleast_1d(idx)
                idx = idx[idx < size] + s
                if max_id is not None:
                    idx = idx[self._s_ids[idx] <= max_id]
                if len(idx) >= k or kk >= size:
                    break
                kk = min(size, kk * 4)
            rows_all.append(idx)
        rows = np.concatenate(rows_all) if rows_all else np.zeros(0, np.int64)
        return self._s_ids[rows], dot_rows(self._s_vecs[rows], q)

    def query(self, vector: np.ndarray, cluster_count: int, k: int = 1, max_id: int | None = None,
              tolerance: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(ids, cosine scores) of the k best frames with |l_F - l_Q| <= p and id <= max_id, best first."""
        if self._n == 0 or k <= 0:
            return np.zeros(0, np.int64), np.zeros(0)
        p = self.tolerance if tolerance is None else int(tolerance)
        q = np.asarray(vector, np.float32).ravel()
        self._maybe_rebuild()
        lo, hi = self._slice(cluster_count, p)
        if hi - lo <= self.brute_force_max:
            ids = self._s_ids[lo:hi]
            scores = dot_rows(self._s_vecs[lo:hi], q)
            if max_id is not None:
                ok = ids <= max_id
                ids, scores = ids[ok], scores[ok]
        else:
            ids, scores = self._kdtree_top_k(q, lo, hi, k, max_id)
        t = slice(self._n_sorted, self._n)
        if t.start < t.stop:
            ok = np.abs(self._counts[t] - cluster_count) <= p
            if max_id is not None:
                ok &= self._ids[t] <= max_id
            ids = np.concatenate([ids, self._ids[t][ok]])
            scores = np.concatenate([scores, dot_rows(self._vecs[t][ok], q)])
        best = top_k(scores, k)
        return ids[best], scores[best].astype(float)
