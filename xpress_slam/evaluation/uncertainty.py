"""Is the uncertainty honest? Predicted covariances against the simulator's truth. Pure maths.

**Poses**: each optimised pose's marginal covariance (``PoseGraph`` marginals, in the poses' frame)
against its true position expressed in that frame by the first pose (the frame's definition: the first
pose is held fixed), not by a best fit, which would hide the drift the covariance must cover. A position
is inside its 3-sigma ellipse when its squared Mahalanobis distance (2 dof) is at most 9; an honest
covariance has about 99 % inside and a median squared distance near 1.39 (the chi-square median of 2
dof); one inflated tenfold in variance has a median of 0.14.

**Loops**: each loop's relative pose ``Z`` against the true ``Z_t``: the error ``e`` in ``Z``'s local
coordinates (``Z = Z_t Exp(e)``) and its squared Mahalanobis distance under the loop's covariance
(3 dof: median 2.37). The ratio of the observed median to that is the factor the covariances are too
small by (``scale``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.stats import chi2

from ..covariance import covariance_to_world
from ..geometry import relative_pose, se2_params, wrap_angle


@dataclass
class Honesty:
    """How predicted covariances fare against the true errors."""

    n: int
    inside_3sigma: float
    """Share of the errors within their 3-sigma ellipse (squared Mahalanobis <= 9)."""
    median_mahalanobis2: float
    """Median squared Mahalanobis distance (chi-square median: 1.39 for 2 dof, 2.37 for 3)."""
    scale: float
    """``median_mahalanobis2`` over the chi-square median: what the covariances would have to be
    multiplied by for the median to be right (1 = honest)."""
    median_sigma_m: float
    """Median predicted standard deviation along the worst direction (m)."""
    median_error_m: float
    """Median true position / translation error (m)."""

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def _honesty(errors: np.ndarray, covariances: np.ndarray, sigma_block: np.ndarray) -> Honesty:
    e = np.asarray(errors, float)
    cov = np.asarray(covariances, float)
    if len(e) == 0:
        return Honesty(0, float("nan"), float("nan"), float("nan"), float("nan"), float("nan"))
    d2 = np.einsum("ni,ni->n", e, np.linalg.solve(cov, e[..., None])[..., 0])
    med = float(np.median(d2))
    sigma = np.sqrt(np.linalg.eigvalsh(sigma_block)[:, -1])  # the worst direction's
    return Honesty(len(e), float(np.mean(d2 <= 9.0)), med, med / float(chi2.median(e.shape[1])),
                   float(np.median(sigma)), float(np.median(np.hypot(e[:, 0], e[:, 1]))))


def pose_honesty(poses: np.ndarray, covariances: np.ndarray, truth: np.ndarray) -> Honesty:
    """Positions of ``poses`` (N, 3, 3) against ``truth`` (N, 3, 3, any frame) carried into the poses'
    frame by the first pose; ``covariances`` (N, 3, 3) in the poses' local coordinates (gtsam's)."""
    poses, truth = np.asarray(poses, float), np.asarray(truth, float)
    in_frame = poses[0] @ relative_pose(truth[0], truth)
    world = covariance_to_world(covariances, poses)[:, :2, :2]
    return _honesty(poses[:, :2, 2] - in_frame[:, :2, 2], world, world)


def loop_honesty(relatives: np.ndarray, covariances: np.ndarray, true_i: np.ndarray,
                 true_j: np.ndarray) -> Honesty:
    """Loops ``relatives`` (N, 3, 3, inv(T_i) @ T_j) with their (N, 3, 3) covariances against the true
    poses of their two frames; the error in each loop's local coordinates (3 dof)."""
    truth = relative_pose(np.asarray(true_i, float).reshape(-1, 3, 3), np.asarray(true_j, float).reshape(-1, 3, 3))
    e = se2_params(relative_pose(truth, np.asarray(relatives, float).reshape(-1, 3, 3))).reshape(-1, 3)
    e[:, 2] = wrap_angle(e[:, 2])
    cov = np.asarray(covariances, float).reshape(-1, 3, 3)
    return _honesty(e, cov, cov[:, :2, :2])
