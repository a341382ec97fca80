"""Honesty of predicted covariances against known errors (evaluation.uncertainty)."""

import numpy as np
import pytest

from xpress_slam.evaluation.uncertainty import loop_honesty, pose_honesty
from xpress_slam.geometry import se2


def _track(n: int) -> np.ndarray:
    return se2(np.arange(n) * 10.0, np.zeros(n), np.linspace(0.0, 3.0, n))


def test_errors_drawn_from_the_covariance_are_honest():
    rng = np.random.default_rng(0)
    n = 4000
    truth = _track(n)
    local = np.tile(np.diag([4.0, 1.0, 1e-4]), (n, 1, 1))  # along the heading 2 m, across 1 m
    est = truth.copy()
    # positions moved by noise drawn in each pose's own frame (the covariance's local coordinates)
    noise = rng.multivariate_normal(np.zeros(2), local[0, :2, :2], n)
    noise[0] = 0.0  # the first pose defines the frame
    est[:, :2, 2] += np.einsum("nij,nj->ni", truth[:, :2, :2], noise)
    # the truth in another frame: rotated and moved, which the first pose undoes
    other = se2(500.0, -300.0, 1.0) @ truth
    h = pose_honesty(est, local, other)
    assert h.inside_3sigma == pytest.approx(1 - np.exp(-4.5), abs=0.01)  # 98.9 % for 2 dof
    assert h.median_mahalanobis2 == pytest.approx(2 * np.log(2), rel=0.08)
    assert h.scale == pytest.approx(1.0, rel=0.08)
    assert h.median_sigma_m == pytest.approx(2.0)
    # ten times the variance: the median drops ten times (inflated: dishonest the other way)
    assert pose_honesty(est, 10 * local, other).median_mahalanobis2 == pytest.approx(0.1 * h.median_mahalanobis2)
    # the covariance not rotated by the heading would not fit the errors
    assert pose_honesty(est, np.tile(np.diag([1.0, 4.0, 1e-4]), (n, 1, 1)), other).scale > 1.5


def test_loop_errors_in_the_loops_local_coordinates():
    rng = np.random.default_rng(1)
    n = 3000
    ti = _track(n)
    tj = ti @ se2(30.0, 5.0, 0.2)
    cov = np.diag([1.0, 0.25, 1e-4])
    e = rng.multivariate_normal(np.zeros(3), cov, n)
    rel = np.array([se2(30.0, 5.0, 0.2) @ se2(*x) for x in e])
    h = loop_honesty(rel, np.tile(cov, (n, 1, 1)), ti, tj)
    assert h.scale == pytest.approx(1.0, rel=0.08)
    assert loop_honesty(rel, np.tile(cov / 50, (n, 1, 1)), ti, tj).scale == pytest.approx(50, rel=0.1)
    assert loop_honesty(rel[:0], np.zeros((0, 3, 3)), ti[:0], tj[:0]).n == 0
