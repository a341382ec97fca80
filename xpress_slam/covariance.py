"""The covariance of a registration: how well matched points pin an SE(2) pose (Censi 2007 style).

A registration (ICP) ends at a pose ``T`` (3x3, source frame -> target frame) with correspondences
``p_i -> q_i``. Its residuals are point-to-point, ``r_i = T p_i - q_i`` (two per point), or
point-to-line, ``r_i = n_i . (T p_i - q_i)`` with the unit normal ``n_i`` of the target's surface at
``q_i`` (one per point). Perturbing the pose on the right, ``T Exp(xi)`` with ``xi = (x, y, yaw)`` in
the frame of ``T`` (gtsam Pose2's local coordinates), moves a source point by
``R [I | (-p_y, p_x)] xi``, so each residual's Jacobian is that (projected on ``n_i``), and the cost's
Gauss-Newton Hessian is ``H = sum J_i^T J_i``. With every residual's noise ``sigma_m`` (per coordinate,
metres), the pose's covariance is ``sigma_m^2 H^-1``; without a given ``sigma_m`` it is estimated from
the residuals, ``sum r_i^2 / (m - 3)`` over the ``m`` scalar residuals (``2 N`` point-to-point, ``N``
point-to-line).

Point-to-line residuals see the sliding of a straight coast: every normal is across it, so the
along-shore direction has no information. Such a direction is not rejected and the Hessian is never
inverted singular: a weak prior (``WEAK_PRIOR_SIGMA_XY_M``, ``WEAK_PRIOR_SIGMA_YAW_RAD``) gives it a
large, finite variance. Point-to-point residuals with fixed correspondences cannot see sliding (a
nearest-neighbour correspondence along a line pins the offset as firmly as a true one).

Pure maths: numpy and scipy, no files.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

WEAK_PRIOR_SIGMA_XY_M = 1000.0
"""Standard deviation of the weak prior on the translation (m): what a direction no point constrains
gets (a radar's whole view is a few km)."""
WEAK_PRIOR_SIGMA_YAW_RAD = np.pi
"""Standard deviation of the weak prior on the yaw (rad)."""


def _jacobians(source_xy: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """(N, 2, 3): d(T Exp(xi) p_i) / d xi at xi = 0, i.e. R [I | (-p_y, p_x)]."""
    p = np.asarray(source_xy, float).reshape(-1, 2)
    local = np.zeros((len(p), 2, 3))
    local[:, 0, 0] = local[:, 1, 1] = 1.0
    local[:, 0, 2], local[:, 1, 2] = -p[:, 1], p[:, 0]
    return np.einsum("ij,njk->nik", np.asarray(pose, float)[:2, :2], local)


def registration_covariance(source_xy: np.ndarray, target_xy: np.ndarray, pose: np.ndarray,
                            normals: np.ndarray | None = None, sigma_m: float | None = None) -> np.ndarray:
    """(3, 3) covariance of (x, y, yaw) of ``pose`` in its local (right-perturbation) coordinates.

    source_xy, target_xy: (N, 2) corresponding points (source frame, target frame); pose: 3x3 SE(2)
    taking the source points to the target frame (the registration's solution); normals: (N, 2) unit
    normals of the target surface at each target point (point-to-line), None = point-to-point;
    sigma_m: the residuals' noise (m), None = estimated from them with m - 3 degrees of freedom. See
    the module docstring.
    """
    src = np.asarray(source_xy, float).reshape(-1, 2)
    tgt = np.asarray(target_xy, float).reshape(-1, 2)
    if len(src) != len(tgt):
        raise ValueError(f"{len(src)} source points but {len(tgt)} target points")
    pose = np.asarray(pose, float)
    jac = _jacobians(src, pose)
    res = src @ pose[:2, :2].T + pose[:2, 2] - tgt  # (N, 2)
    if normals is not None:
        n = np.asarray(normals, float).reshape(-1, 2)
        if len(n) != len(src):
            raise ValueError(f"{len(n)} normals for {len(src)} points")
        jac = np.einsum("ni,nik->nk", n, jac)[:, None, :]  # (N, 1, 3)
        res = np.einsum("ni,ni->n", n, res)[:, None]
    hessian = np.einsum("nri,nrj->ij", jac, jac)
    if sigma_m is None:
        dof = res.size - 3
        variance = float(np.sum(res ** 2) / dof) if dof > 0 else WEAK_PRIOR_SIGMA_XY_M ** 2
    else:
        variance = float(sigma_m) ** 2
    prior = np.diag([WEAK_PRIOR_SIGMA_XY_M ** -2, WEAK_PRIOR_SIGMA_XY_M ** -2, WEAK_PRIOR_SIGMA_YAW_RAD ** -2])
    information = hessian / max(variance, 1e-12) + prior
    cov = np.linalg.inv(information)
    return 0.5 * (cov + cov.T)


def surface_normals(target_xy: np.ndarray, at_xy: np.ndarray, k: int = 8,
                    tree: cKDTree | None = None) -> np.ndarray:
    """(M, 2) unit normals of the surface the ``target_xy`` points sample, at each point of ``at_xy``: the
    direction of least spread of its ``k`` nearest target points (the smallest eigenvector of their
    scatter). Needs at least ``k`` target points."""
    target = np.asarray(target_xy, float).reshape(-1, 2)
    at = np.asarray(at_xy, float).reshape(-1, 2)
    if len(target) < k:
        raise ValueError(f"{len(target)} target points, need at least {k} for a normal")
    if len(at) == 0:
        return np.zeros((0, 2))
    tree = tree if tree is not None else cKDTree(target)
    _, idx = tree.query(at, k=k)
    nb = target[idx]
    nb = nb - nb.mean(axis=1, keepdims=True)
    _, vecs = np.linalg.eigh(np.einsum("mki,mkj->mij", nb, nb))
    return vecs[:, :, 0]


def covariance_to_world(covariance: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """A pose's (..., 3, 3) covariance in its local coordinates (right perturbation) carried into the
    frame the ``pose`` (..., 3, 3) is expressed in: the translation block rotated by the pose's yaw."""
    cov = np.asarray(covariance, float)
    a = np.zeros(np.shape(pose)[:-2] + (3, 3))
    a[..., :2, :2] = np.asarray(pose, float)[..., :2, :2]
    a[..., 2, 2] = 1.0
    return a @ cov @ np.swapaxes(a, -1, -2)


def position_sigma_m(covariance: np.ndarray) -> np.ndarray:
    """Standard deviation of the position along its worst direction: the square root of the largest
    eigenvalue of the (x, y) block of (..., 3, 3) covariances (any frame: a rotation keeps it)."""
    cov = np.asarray(covariance, float)
    return np.sqrt(np.maximum(np.linalg.eigvalsh(cov[..., :2, :2])[..., -1], 0.0))
