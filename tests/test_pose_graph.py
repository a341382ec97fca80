"""Pose graph: a drifting square loop is fixed by one correct loop and not broken by one wrong one."""

from __future__ import annotations

import numpy as np
import pytest

from xpress_slam.backend.config import PoseGraphConfig
from xpress_slam.backend import pose_graph
from xpress_slam.backend.pose_graph import PoseGraph, chain_graph
from xpress_slam.geometry import relative_pose, se2, se2_params

SIDE_M, STEPS_PER_SIDE = 200.0, 10


def square_truth() -> np.ndarray:
    """A closed square, counter-clockwise, 4 * STEPS_PER_SIDE steps; the last pose is the first."""
    step = se2(SIDE_M / STEPS_PER_SIDE, 0.0, 0.0)
    turn = se2(0.0, 0.0, np.pi / 2)
    poses = [np.eye(3)]
    for side in range(4):
        for k in range(STEPS_PER_SIDE):
            nxt = poses[-1] @ step
            if k == STEPS_PER_SIDE - 1:
                nxt = nxt @ turn
            poses.append(nxt)
    return np.array(poses)


def drifting_odometry(truth: np.ndarray, yaw_bias_deg: float = 0.6, scale: float = 1.03) -> np.ndarray:
    """Integrate the true steps with a yaw bias and a scale error: the classic drift."""
    out = [truth[0]]
    for a, b in zip(truth[:-1], truth[1:]):
        rel = se2_params(relative_pose(a, b))
        out.append(out[-1] @ se2(rel[0] * scale, rel[1] * scale, rel[2] + np.deg2rad(yaw_bias_deg)))
    return np.array(out)


def position_error(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.hypot(a[:, 0, 2] - b[:, 0, 2], a[:, 1, 2] - b[:, 1, 2])


@pytest.fixture
def odom_noise(monkeypatch) -> PoseGraphConfig:
    """The default config with odometry noise that describes the drift of ``drifting_odometry`` (3 % scale,
    0.6 deg per 20 m)."""
    monkeypatch.setattr(pose_graph, "ODOM_SIGMA_XY_PER_M", 0.03)
    monkeypatch.setattr(pose_graph, "ODOM_SIGMA_YAW_DEG_PER_M", 0.03)
    return PoseGraphConfig()


@pytest.fixture()
def square():
    truth = square_truth()
    return truth, drifting_odometry(truth)


def test_square_closes_with_one_loop(square, odom_noise):
    truth, odom = square
    n = len(truth)
    drift_before = position_error(odom, truth)
    assert drift_before[-1] > 40.0  # the drift is real
    graph = chain_graph(odom, odom_noise)
    graph.add_loop(0, n - 1, relative_pose(truth[0], truth[-1]))
    res = graph.optimize()
    err = position_error(res.poses, truth)
    assert err[-1] < 2.0
    assert err.max() < 0.2 * drift_before.max()
    assert res.final_error < res.initial_error
    assert res.loop_residuals_sigma[0] < 1.0


@pytest.mark.parametrize("kernel, bound_m", [("cauchy", 15.0), ("dcs", 15.0), ("gnc", 15.0), ("huber", 40.0)])
def test_wrong_loop_stays_bounded_under_robust_kernel(square, kernel, bound_m, odom_noise):
    """Redescending kernels ignore the wrong loop; Huber (convex) only bounds its pull."""
    truth, odom = square
    n = len(truth)
    cfg = odom_noise.model_copy(update={"robust_kernel": kernel})
    graph = chain_graph(odom, cfg)
    graph.add_loop(0, n - 1, relative_pose(truth[0], truth[-1]))
    # wrong: claims the middle of side 1 is where the middle of side 3 is
    graph.add_loop(STEPS_PER_SIDE // 2, 5 * STEPS_PER_SIDE // 2, np.eye(3))
    res = graph.optimize()
    robust = position_error(res.poses, truth)

    plain = chain_graph(odom, odom_noise.model_copy(update={"robust_kernel": "none"}))
    plain.add_loop(0, n - 1, relative_pose(truth[0], truth[-1]))
    plain.add_loop(STEPS_PER_SIDE // 2, 5 * STEPS_PER_SIDE // 2, np.eye(3))
    broken = position_error(plain.optimize().poses, truth)

    assert broken.max() > 150.0  # a Gaussian loop really is pulled by the wrong factor
    assert robust.max() < bound_m
    assert res.loop_weights[1] < 0.1 * res.loop_weights[0]  # the wrong loop is the one down-weighted


def test_isam2_matches_batch(square, odom_noise):
    truth, odom = square
    n = len(truth)
    batch = chain_graph(odom, odom_noise)
    batch.add_loop(0, n - 1, relative_pose(truth[0], truth[-1]))
    inc = PoseGraph(odom_noise.model_copy(update={"optimizer": "isam2"}))
    for k, p in enumerate(odom):
        inc.add_pose(p)
        if k:
            inc.add_odometry(k - 1, k, relative_pose(odom[k - 1], p))
        if k % 10 == 0:
            inc.update()
    inc.add_loop(0, n - 1, relative_pose(truth[0], truth[-1]))
    inc.update()
    a, b = batch.optimize().poses, inc.optimize().poses
    assert position_error(a, b).max() < 0.2


def test_isam2_reports_the_update_steps_that_made_its_estimate(square, odom_noise):
    truth, odom = square
    n = len(truth)
    graph = PoseGraph(odom_noise.model_copy(update={"optimizer": "isam2"}))
    for k, p in enumerate(odom):
        graph.add_pose(p)
        if k:
            graph.add_odometry(k - 1, k, relative_pose(odom[k - 1], p))
        if k % 10 == 0:  # 5 incremental updates (k = 0, 10, ..., 40)
            graph.update()
    graph.add_loop(0, n - 1, relative_pose(truth[0], truth[-1]))
    graph.update()
    # 6 during the build, then optimize's own: the last fold-in and 3 relinearisation steps
    assert graph.optimize().iterations == 6 + 4
    once = chain_graph(odom, odom_noise.model_copy(update={"optimizer": "isam2"}))
    assert once.optimize().iterations == 4


def test_gnc_reports_its_outer_iterations(square, odom_noise):
    from xpress_slam.backend.pose_graph import gnc_iterations

    truth, odom = square
    n = len(truth)
    graph = chain_graph(odom, odom_noise.model_copy(update={"robust_kernel": "gnc"}))
    graph.add_loop(0, n - 1, relative_pose(truth[0], truth[-1]))
    graph.add_loop(STEPS_PER_SIDE // 2, 5 * STEPS_PER_SIDE // 2, np.eye(3))  # wrong: GNC must work on it
    res = graph.optimize()
    assert 1 <= res.iterations < 100
    # the count read from gtsam's summary: the index of the last iteration, + 1 when it converged
    assert gnc_iterations("weightsConverged = true \nfinal iterations: 3\nfinal lambda: 0.8\n", 100) == 4
    assert gnc_iterations("checkCostConvergence = true (prev. cost = 1, curr. cost = 1)\nfinal iterations: 0\n",
                          100) == 1
    assert gnc_iterations("final iterations: 100\n", 100) == 100
    assert gnc_iterations("GNC Optimizer stopped because maximum residual at initialization is small.\n", 100) == 0
    # every loop already fits: GNC stops before its first iteration
    clean = chain_graph(truth, odom_noise.model_copy(update={"robust_kernel": "gnc"}))
    clean.add_loop(0, n - 1, relative_pose(truth[0], truth[-1]))
    assert clean.optimize().iterations == 0


def test_odometry_noise_grows_with_motion():
    assert (pose_graph.ODOM_SIGMA_XY_M, pose_graph.ODOM_SIGMA_XY_PER_M) == (0.5, 0.02)
    g = PoseGraph(PoseGraphConfig())
    short, long = g.odometry_sigmas(se2(1.0, 0, 0)), g.odometry_sigmas(se2(100.0, 0, 0))
    assert short[0] == pytest.approx(0.52)
    assert long[0] == pytest.approx(2.5)
    assert long[2] > short[2]


def test_g2o_export_records(monkeypatch):
    truth = square_truth()[:4]
    monkeypatch.setattr(pose_graph, "ODOM_SIGMA_XY_PER_M", 0.0)
    g = chain_graph(truth, PoseGraphConfig())
    g.add_loop(0, 3, relative_pose(truth[0], truth[3]), sigma_xy_m=2.0)
    text = g.to_g2o()
    lines = text.strip().splitlines()
    assert sum(line.startswith("VERTEX_SE2") for line in lines) == 4
    edges = [line.split() for line in lines if line.startswith("EDGE_SE2")]
    assert len(edges) == 4
    first = edges[0]
    assert (first[1], first[2]) == ("0", "1")
    assert float(first[3]) == pytest.approx(SIDE_M / STEPS_PER_SIDE)
    assert float(first[6]) == pytest.approx(1 / 0.25)  # information = 1 / sigma^2
    assert float(edges[-1][6]) == pytest.approx(1 / 4.0)
    assert lines[-1] == "FIX 0"
    v3 = [line.split() for line in lines if line.startswith("VERTEX_SE2 3 ")][0]
    assert float(v3[2]) == pytest.approx(truth[3, 0, 2])


def test_bad_edge_is_an_error():
    g = chain_graph(square_truth()[:3])
    with pytest.raises(ValueError):
        g.add_loop(0, 7, np.eye(3))


def _noisy(rel: np.ndarray, cov: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A measurement of ``rel`` perturbed on the right by noise of covariance ``cov``."""
    return rel @ se2(*rng.multivariate_normal(np.zeros(3), cov))


def test_marginals_match_the_monte_carlo_scatter():
    """A chain of 8 poses with a loop from the last to the first, every factor with a full covariance
    of its own; the noise is drawn from those covariances, so the scatter of the optimised poses over
    many draws is what the marginal covariances must predict (first pose held fixed)."""
    from xpress_slam.covariance import covariance_to_world

    rng = np.random.default_rng(3)
    truth = [np.eye(3)]
    for _ in range(7):
        truth.append(truth[-1] @ se2(20.0, 0.0, np.deg2rad(40.0)))
    truth = np.array(truth)
    cov_odom = np.array([[0.30, 0.05, 0.002], [0.05, 0.10, 0.001], [0.002, 0.001, 1e-4]])
    cov_loop = np.array([[1.0, -0.2, 0.0], [-0.2, 0.5, 0.0], [0.0, 0.0, 4e-4]])
    cfg = PoseGraphConfig(robust_kernel="none")
    errors, predicted = [], None
    for _ in range(400):
        graph = PoseGraph(cfg)
        graph.add_pose(truth[0])
        odo = truth[0]
        for k in range(1, len(truth)):
            z = _noisy(relative_pose(truth[k - 1], truth[k]), cov_odom, rng)
            odo = odo @ z
            graph.add_pose(odo)
            graph.add_odometry(k - 1, k, z, covariance=cov_odom)
        graph.add_loop(len(truth) - 1, 0, _noisy(relative_pose(truth[-1], truth[0]), cov_loop, rng),
                       covariance=cov_loop)
        res = graph.optimize()
        if predicted is None:
            predicted = covariance_to_world(res.covariances, res.poses)
        e = se2_params(res.poses) - se2_params(truth)
        errors.append(e)
    errors = np.array(errors)  # (runs, poses, 3)
    for k in (3, 5, 7):
        sample = np.cov(errors[:, k].T)
        assert np.allclose(np.diag(sample), np.diag(predicted[k]), rtol=0.2), k
    # the loop shrinks the far end's uncertainty against the open chain's
    chain = PoseGraph(cfg)
    for k, p in enumerate(truth):
        chain.add_pose(p)
        if k:
            chain.add_odometry(k - 1, k, relative_pose(truth[k - 1], p), covariance=cov_odom)
    open_end = chain.optimize().covariances[7]
    assert np.trace(predicted[7][:2, :2]) < 0.5 * np.trace(open_end[:2, :2])


def test_full_covariance_factor_weighs_by_direction(monkeypatch):
    """A loop known well across and poorly along one axis pulls the end of a drifted chain across only."""
    truth = np.array([se2(10.0 * k, 0.0, 0.0) for k in range(11)])
    odom = truth.copy()
    odom[:, :2, 2] += np.linspace(0, 1, 11)[:, None] * np.array([8.0, 8.0])  # drifted 8 m each way
    graph = PoseGraph(PoseGraphConfig(robust_kernel="none"))
    for k, p in enumerate(odom):
        graph.add_pose(p)
        if k:
            graph.add_odometry(k - 1, k, relative_pose(odom[k - 1], p))
    graph.add_loop(0, 10, relative_pose(truth[0], truth[10]), covariance=np.diag([1e6, 0.01, 1e-6]))
    end = graph.optimize().poses[10]
    assert abs(end[1, 2]) < 0.5  # across (y): pulled onto the truth
    assert abs(end[0, 2] - odom[10, 0, 2]) < 0.5  # along (x): left where the odometry had it
    monkeypatch.setattr(pose_graph, "LOOP_SIGMA_XY_M", 0.1)
    fixed = PoseGraph(PoseGraphConfig(robust_kernel="none", loop_covariance="fixed"))
    for k, p in enumerate(odom):
        fixed.add_pose(p)
        if k:
            fixed.add_odometry(k - 1, k, relative_pose(odom[k - 1], p))
    fixed.add_loop(0, 10, relative_pose(truth[0], truth[10]), covariance=np.diag([1e6, 0.01, 1e-6]))
    assert abs(fixed.optimize().poses[10][0, 2] - odom[10, 0, 2]) > 6.0  # fixed sigmas ignore it


def test_g2o_export_writes_the_full_information_matrix():
    truth = square_truth()[:3]
    g = chain_graph(truth)
    cov = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 0.01]])
    g.add_loop(0, 2, relative_pose(truth[0], truth[2]), covariance=cov)
    edge = [line.split() for line in g.to_g2o().splitlines() if line.startswith("EDGE_SE2")][-1]
    info = np.linalg.inv(cov)
    assert [float(v) for v in edge[6:]] == pytest.approx([info[0, 0], info[0, 1], info[0, 2], info[1, 1],
                                                          info[1, 2], info[2, 2]])


def test_bad_covariance_is_an_error():
    g = chain_graph(square_truth()[:3])
    with pytest.raises(ValueError, match="positive definite"):
        g.add_loop(0, 2, np.eye(3), covariance=np.diag([1.0, -1.0, 1.0]))
