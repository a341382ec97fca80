"""Set consistency of loop closures: pairwise consistency maximisation (PCM, Mangelson et al. 2018).

Each verified loop is a measurement ``Z = inv(T_i) @ T_j`` between an earlier keyframe ``i`` and a
later one ``j``. Two loops ``a`` and ``b`` can both be true only if the cycle they close with the
odometry is (nearly) the identity::

    E_ab = inv(Z_b) @ inv(O(i_a -> i_b)) @ Z_a @ O(j_a -> j_b)

where ``O(p -> q) = inv(T_p) @ T_q`` is the odometry's relative pose. Its covariance is the loops'
(ICP) noise plus what the odometry can have drifted over the distance travelled between the two
loops' ends, carried through the cycle with SE(2) adjoints (first order). The pair is consistent
when the squared Mahalanobis norm of ``log(E_ab)`` is within the ``CHI2_QUANTILE`` of a chi-square
with 3 degrees of freedom. The loops kept are a maximum clique of that consistency graph: the
largest set of loops that can all be true together. Wrong loops rarely agree with each other the
way true ones do, so they fall out; the robust kernel of the pose graph stays as a second guard.

Pure maths: no files, no plots; state is plain numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import chdtri

from ..geometry import se2_inverse, se2_params, wrap_angle

CHI2_QUANTILE = 0.99
"""Two loops agree when their cycle through the odometry is within this chi-square (3 dof) quantile."""
LOOP_COVARIANCE = "fixed"
"""A loop's noise in the cycles: 'fixed' (``LOOP_SIGMA_XY_M`` / ``LOOP_SIGMA_YAW_DEG``) or 'registration'
(its ICP's covariance, ``cycle_errors``'s ``loop_covariances``)."""
LOOP_SIGMA_XY_M = 3.0
"""Noise of a verified loop's translation (ICP: about a radar pixel)."""
LOOP_SIGMA_YAW_DEG = 0.5
"""Noise of a verified loop's yaw."""
ODOMETRY_SIGMA_XY_M = 2.0
"""Odometry error of a relative pose: this constant ..."""
ODOMETRY_SIGMA_PER_M = 0.02
"""... plus this share of the distance (radar odometry drifts 1-2 %) ..."""
ODOMETRY_SIGMA_DEG = 0.5
"""... and a heading error: this constant ..."""
ODOMETRY_SIGMA_DEG_PER_100M = 0.3
"""... plus this per 100 m travelled (the heading error also moves the far end)."""


def adjoint(m: np.ndarray) -> np.ndarray:
    """SE(2) adjoint of (..., 3, 3) poses for tangent vectors (x, y, yaw): [[R, (t_y, -t_x)], [0, 1]]."""
    m = np.asarray(m, float)
    out = np.zeros(m.shape[:-2] + (3, 3))
    out[..., :2, :2] = m[..., :2, :2]
    out[..., 0, 2] = m[..., 1, 2]
    out[..., 1, 2] = -m[..., 0, 2]
    out[..., 2, 2] = 1.0
    return out


def odometry_covariance(distance_m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) covariance of the odometry's relative pose over ``distance_m`` of travel: a heading
    error growing with the distance, which also moves the end point (lever of half the distance),
    plus a translation error growing with the distance."""
    d = np.abs(np.asarray(distance_m, float))
    s_yaw = np.deg2rad(ODOMETRY_SIGMA_DEG_PER_100M) * d / 100.0
    s_xy = ODOMETRY_SIGMA_XY_M + ODOMETRY_SIGMA_PER_M * d + 0.5 * s_yaw * d
    out = np.zeros(d.shape + (3, 3))
    out[..., 0, 0] = out[..., 1, 1] = s_xy ** 2
    out[..., 2, 2] = s_yaw ** 2 + np.deg2rad(ODOMETRY_SIGMA_DEG) ** 2
    return out


def _sandwich(a: np.ndarray, cov: np.ndarray) -> np.ndarray:
    return a @ cov @ np.swapaxes(a, -1, -2)


def cycle_errors(i: np.ndarray, j: np.ndarray, relatives: np.ndarray, poses: np.ndarray, distance_m: np.ndarray,
                 loop_covariances: np.ndarray | None = None) -> np.ndarray:
    """(n, n) squared Mahalanobis norms of the cycle of every pair of loops (see the module docstring).

    i, j: (n,) frame indices of each loop (earlier, later); relatives: (n, 3, 3) inv(T_i) @ T_j;
    poses: (F, 3, 3) odometry poses of every frame; distance_m: (F,) odometry distance travelled;
    loop_covariances: (n, 3, 3) each loop's covariance (its registration's), None = the fixed
    ``LOOP_SIGMA_*``.
    """
    i, j = np.asarray(i, np.int64), np.asarray(j, np.int64)
    z = np.asarray(relatives, float).reshape(-1, 3, 3)
    n = len(i)
    if n == 0:
        return np.zeros((0, 0))
    poses = np.asarray(poses, float)
    dist = np.asarray(distance_m, float)
    ta, tb = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")  # row a, column b
    inv_p = se2_inverse(poses)
    o_i = inv_p[i[ta]] @ poses[i[tb]]  # O(i_a -> i_b)
    o_j = inv_p[j[ta]] @ poses[j[tb]]  # O(j_a -> j_b)
    z_a, z_b = z[ta], z[tb]
    inv_zb, inv_oi = se2_inverse(z_b), se2_inverse(o_i)
    e = inv_zb @ inv_oi @ z_a @ o_j
    # right perturbations carried to the end of the product E = F1 F2 F3 F4
    if loop_covariances is None:
        fixed = np.diag([LOOP_SIGMA_XY_M ** 2, LOOP_SIGMA_XY_M ** 2, np.deg2rad(LOOP_SIGMA_YAW_DEG) ** 2])
        cov_za = cov_zb = fixed
    else:
        covs = np.asarray(loop_covariances, float).reshape(-1, 3, 3)
        cov_za, cov_zb = covs[ta], covs[tb]
    cov_oi = odometry_covariance(dist[i[tb]] - dist[i[ta]])
    cov_oj = odometry_covariance(dist[j[tb]] - dist[j[ta]])
    after_2 = z_a @ o_j  # F3 F4
    after_1 = inv_oi @ after_2  # F2 F3 F4
    cov = (_sandwich(adjoint(se2_inverse(after_1)) @ adjoint(z_b), cov_zb)  # F1 = inv(Z_b)
           + _sandwich(adjoint(se2_inverse(after_2)) @ adjoint(o_i), cov_oi)  # F2 = inv(O_i)
           + _sandwich(adjoint(se2_inverse(o_j)), cov_za)  # F3 = Z_a
           + cov_oj)  # F4 = O_j
    r = se2_params(e)
    r[..., 2] = wrap_angle(r[..., 2])
    m2 = np.einsum("...i,...i->...", r, np.linalg.solve(cov, r[..., None])[..., 0])
    m2 = np.maximum(m2, m2.T)  # the cycle of (a, b) is that of (b, a) inverted: keep the stricter
    np.fill_diagonal(m2, 0.0)
    return m2


def greedy_clique(adj: np.ndarray, max_roots: int = 64) -> list[int]:
    """A large clique fast (after the heuristic of Pattabiraman et al. 2015): from each of the
    ``max_roots`` best-connected vertices, grow a clique by adding the candidate with the most
    neighbours among the remaining candidates; keep the largest."""
    n = len(adj)
    best: list[int] = []
    a = adj.astype(np.int32)
    degree = a.sum(axis=1)
    for v in np.argsort(-degree, kind="stable")[:max_roots]:
        if degree[v] + 1 <= len(best):
            break  # no clique through v (or any later vertex) can be larger
        clique, cand = [int(v)], adj[v].copy()
        inside = a[:, cand].sum(axis=1)  # each vertex's neighbours among the candidates
        while cand.any():
            idx = np.flatnonzero(cand)
            u = int(idx[np.argmax(inside[idx])])
            clique.append(u)
            dropped = cand & ~adj[u]
            dropped[u] = True
            cand &= ~dropped
            inside -= a[:, dropped].sum(axis=1)
        if len(clique) > len(best):
            best = clique
    return sorted(best) if n else []


def max_clique(adjacency: np.ndarray, max_steps: int = 2000) -> list[int]:
    """A maximum clique of an undirected graph given as a boolean (n, n) matrix (sorted vertex list).

    Branch and bound with a greedy-colouring bound (Tomita & Seki's MCQ) on Python-int bitsets, seeded
    with ``greedy_clique``; exact unless it needs more than ``max_steps`` branches (a dense graph of
    hundreds of loops can), then the largest clique found by then.
    """
    adj = np.asarray(adjacency, bool).copy()
    n = len(adj)
    if n == 0:
        return []
    np.fill_diagonal(adj, False)
    nbr = [sum(1 << int(k) for k in np.flatnonzero(adj[v])) for v in range(n)]
    best = greedy_clique(adj)
    steps = 0

    def colour_bound(cand: int) -> list[tuple[int, int]]:
        """Vertices of ``cand`` with greedy colour numbers, in increasing colour order."""
        out, colour, rest = [], 0, cand
        while rest:
            colour += 1
            avail = rest
            while avail:
                v = (avail & -avail).bit_length() - 1
                avail &= ~(1 << v) & ~nbr[v]
                rest &= ~(1 << v)
                out.append((v, colour))
        return out

    def expand(clique: list[int], cand: int) -> None:
        nonlocal best, steps
        for v, colour in reversed(colour_bound(cand)):
            if len(clique) + colour <= len(best) or steps >= max_steps:
                return
            steps += 1
            new = clique + [v]
            sub = cand & nbr[v]
            if sub:
                expand(new, sub)
            elif len(new) > len(best):
                best = sorted(new)
            cand &= ~(1 << v)

    expand([], (1 << n) - 1)
    return sorted(best)


@dataclass
class ConsistencyResult:
    """The outcome of the set-consistency step over ``n`` loops."""

    kept: list[int]
    """Indices of the loops in the maximum consistent set (sorted)."""
    mahalanobis2: np.ndarray
    """(n, n) squared Mahalanobis norm of every pair's cycle."""
    threshold: float
    """A pair is consistent when its value is at most this (chi-square quantile, 3 dof)."""

    @property
    def consistent(self) -> np.ndarray:
        return self.mahalanobis2 <= self.threshold

    def agreement(self, k: int) -> int:
        """How many of the kept loops loop ``k`` is consistent with (itself excluded)."""
        return int(sum(self.consistent[k, m] for m in self.kept if m != k))


def consistent_loops(i: np.ndarray, j: np.ndarray, relatives: np.ndarray, poses: np.ndarray,
                     distance_m: np.ndarray, loop_covariances: np.ndarray | None = None) -> ConsistencyResult:
    """PCM over loops (i, j, relative) given the odometry ``poses`` and travelled ``distance_m`` per frame
    (and each loop's covariance, ``cycle_errors``)."""
    m2 = cycle_errors(i, j, relatives, poses, distance_m, loop_covariances)
    threshold = float(chdtri(3, 1.0 - CHI2_QUANTILE))  # the chi-square quantile of 3 dof
    kept = max_clique(m2 <= threshold) if len(m2) else []
    return ConsistencyResult(kept, m2, threshold)
