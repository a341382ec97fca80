"""The registration covariance against answers known in closed form and against Monte-Carlo scatter."""

import numpy as np
import pytest

from xpress_slam.covariance import (WEAK_PRIOR_SIGMA_XY_M, covariance_to_world, registration_covariance,
                                    surface_normals)
from xpress_slam.geometry import fit_rigid_2d, relative_pose, se2, se2_params, transform_points

POSE = se2(40.0, -25.0, 0.6)


def _ring(n: int, radius: float) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return radius * np.column_stack([np.cos(a), np.sin(a)])


def test_ring_point_to_point_is_isotropic_sigma2_over_n():
    n, sigma = 400, 0.7
    src = _ring(n, 300.0)
    cov = registration_covariance(src, transform_points(POSE, src), POSE, sigma_m=sigma)
    # the ring is centred on the source origin: translation and yaw decouple, sigma^2 / N each way
    assert cov[0, 0] == pytest.approx(sigma ** 2 / n, rel=1e-3)
    assert cov[1, 1] == pytest.approx(sigma ** 2 / n, rel=1e-3)
    assert abs(cov[0, 1]) < 1e-3 * cov[0, 0]
    assert cov[2, 2] == pytest.approx(sigma ** 2 / (n * 300.0 ** 2), rel=1e-3)
    # four times the points, a quarter of the variance
    src4 = _ring(4 * n, 300.0)
    cov4 = registration_covariance(src4, transform_points(POSE, src4), POSE, sigma_m=sigma)
    assert cov4[0, 0] == pytest.approx(cov[0, 0] / 4, rel=1e-3)


def test_straight_line_point_to_line_leaves_the_along_line_direction_free():
    # a straight coast along the target's x axis, seen from a pose turned by 0.6 rad
    x = np.linspace(-500.0, 500.0, 200)
    tgt = np.column_stack([x, np.full_like(x, 80.0)])
    src = transform_points(np.linalg.inv(POSE), tgt)
    normals = np.tile([0.0, 1.0], (len(x), 1))
    cov = registration_covariance(src, tgt, POSE, normals=normals, sigma_m=1.0)
    world = covariance_to_world(cov, POSE)
    assert world[0, 0] > 0.5 * WEAK_PRIOR_SIGMA_XY_M ** 2  # along the line: only the weak prior
    assert world[1, 1] < 0.1  # across: pinned (1 m noise, 200 points)
    assert np.all(np.isfinite(cov)) and np.all(np.linalg.eigvalsh(cov) > 0)


def test_straight_line_normals_come_out_across_the_line():
    x = np.linspace(-500.0, 500.0, 200)
    line = np.column_stack([x, 0.3 * x + 5.0])
    n = surface_normals(line, line[50:60])
    expected = np.array([-0.3, 1.0]) / np.hypot(0.3, 1.0)
    assert np.allclose(np.abs(n @ expected), 1.0, atol=1e-6)


def test_sigma_estimated_from_the_residuals():
    rng = np.random.default_rng(1)
    src = rng.uniform(-400, 400, (2000, 2))
    sigma = 1.5
    tgt = transform_points(POSE, src) + rng.normal(0, sigma, src.shape)
    r, t = fit_rigid_2d(src, tgt)
    est = se2(t[0], t[1], np.arctan2(r[1, 0], r[0, 0]))
    cov_est = registration_covariance(src, tgt, est)
    cov_known = registration_covariance(src, tgt, est, sigma_m=sigma)
    assert np.allclose(np.diag(cov_est), np.diag(cov_known), rtol=0.1)


def _monte_carlo(src, normals, sigma, runs, rng):
    """Sample covariance of the least-squares pose from noisy correspondences (noise along the normals
    for point-to-line, isotropic for point-to-point), errors in the pose's local coordinates."""
    errors = []
    tgt0 = transform_points(POSE, src)
    for _ in range(runs):
        if normals is None:
            tgt = tgt0 + rng.normal(0, sigma, src.shape)
            r, t = fit_rigid_2d(src, tgt)
            est = se2(t[0], t[1], np.arctan2(r[1, 0], r[0, 0]))
        else:
            tgt = tgt0 + normals * rng.normal(0, sigma, (len(src), 1))
            est = _point_to_line_fit(src, tgt, normals, POSE)
        errors.append(se2_params(relative_pose(POSE, est)))
    return np.cov(np.array(errors).T)


def _point_to_line_fit(src, tgt, normals, guess):
    """Gauss-Newton on the point-to-line cost (a few steps from a close guess)."""
    pose = guess.copy()
    local = np.zeros((len(src), 2, 3))
    local[:, 0, 0] = local[:, 1, 1] = 1.0
    local[:, 0, 2], local[:, 1, 2] = -src[:, 1], src[:, 0]
    for _ in range(5):
        jac = np.einsum("ni,ij,njk->nk", normals, pose[:2, :2], local)
        res = np.einsum("ni,ni->n", normals, transform_points(pose, src) - tgt)
        pose = pose @ se2(*np.linalg.solve(jac.T @ jac, -jac.T @ res))
    return pose


@pytest.mark.parametrize("kind", ["point", "line"])
def test_monte_carlo_agrees_with_the_formula(kind):
    rng = np.random.default_rng(7)
    # an irregular coast: points off-centre, so translation and yaw are correlated
    src = rng.uniform([-200.0, 300.0], [600.0, 900.0], (150, 2))
    normals = None
    if kind == "line":
        a = rng.uniform(0, 2 * np.pi, len(src))
        normals = np.column_stack([np.cos(a), np.sin(a)])
    sigma = 2.0
    cov = registration_covariance(src, transform_points(POSE, src), POSE, normals=normals, sigma_m=sigma)
    sample = _monte_carlo(src, normals, sigma, 3000, rng)
    assert np.allclose(np.diag(sample), np.diag(cov), rtol=0.2)
    corr = cov[0, 2] / np.sqrt(cov[0, 0] * cov[2, 2])
    corr_mc = sample[0, 2] / np.sqrt(sample[0, 0] * sample[2, 2])
    assert abs(corr) > 0.3 and corr_mc == pytest.approx(corr, abs=0.1)


def test_too_few_points_give_the_weak_prior_not_an_error():
    cov = registration_covariance(np.zeros((1, 2)), np.zeros((1, 2)), np.eye(3))
    assert np.all(np.isfinite(cov)) and cov[0, 0] > 1e5


def test_mismatched_inputs_are_refused():
    with pytest.raises(ValueError, match="target points"):
        registration_covariance(np.zeros((3, 2)), np.zeros((4, 2)), np.eye(3))


def test_covariance_to_world_rotates_the_translation_block():
    cov = np.diag([4.0, 1.0, 0.01])
    world = covariance_to_world(cov, se2(5.0, 5.0, np.pi / 2))
    assert np.allclose(world, np.diag([1.0, 4.0, 0.01]))
