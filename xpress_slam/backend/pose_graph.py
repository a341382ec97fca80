"""A small planar pose graph over gtsam: Pose2 nodes, odometry and robust loop factors, LM or iSAM2.

Pure maths, no files: ``g2o_records`` / ``to_g2o`` give the graph as g2o text for a writer in
``xpress_slam.io``. Poses go in and come out as 3x3 SE(2) matrices (``xpress_slam.geometry``), so
nothing outside this module sees gtsam types.

Noise: the odometry factor of a step of length ``d`` has sigma ``s0 + s1 * d`` (translation and yaw
alike), so a long step is trusted less than a short one; loop factors carry a robust kernel (Cauchy
by default; Huber, DCS, or graduated non-convexity with a truncated quadratic) so that one wrong loop
cannot pull the whole trajectory.
"""

from __future__ import annotations

import logging
import os
import re
import sys
import tempfile
import time
from dataclasses import dataclass, field
from typing import Callable, TypeVar

import gtsam
import numpy as np

from ..geometry import relative_pose, se2, se2_params, wrap_angle
from .config import PoseGraphConfig

log = logging.getLogger(__name__)

DEFAULT_KERNEL_WIDTH = {"cauchy": 5.0, "huber": 3.0, "dcs": 100.0, "gnc": 5.0, "none": 1.0}
"""Per kernel, a width that lets a correct loop through a drift of tens of sigmas (tests/test_pose_graph)."""


def _pose2(m: np.ndarray) -> gtsam.Pose2:
    x, y, yaw = se2_params(m)
    return gtsam.Pose2(float(x), float(y), float(yaw))


def _matrix(p: gtsam.Pose2) -> np.ndarray:
    return se2(p.x(), p.y(), p.theta())


@dataclass(frozen=True)
class Edge:
    """One between-factor: the pose of ``j`` seen from ``i`` with its standard deviations."""

    i: int
    j: int
    relative: np.ndarray
    """3x3 SE(2) measurement, inv(T_i) @ T_j."""
    sigmas: tuple[float, float, float]
    """(x m, y m, yaw rad)."""
    kind: str
    """'odometry' or 'loop'."""


@dataclass
class OptimizationResult:
    poses: np.ndarray
    """(N, 3, 3) optimised poses."""
    initial_error: float
    final_error: float
    iterations: int
    """Levenberg-Marquardt: its iterations; GNC: its outer (re-weighting) iterations; iSAM2: the
    ``ISAM2.update`` steps that made the estimate (the incremental ones during the run included)."""
    time_s: float
    loop_residuals_sigma: np.ndarray
    """Per loop factor: its residual after optimisation in units of its own sigma (max over x, y, yaw)."""
    loop_weights: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """GNC inlier weights of the loop factors (1 = inlier), or ones for other kernels."""


class PoseGraph:
    """Pose2 graph: ``add_pose`` / ``add_odometry`` / ``add_loop``, then ``optimize``.

    The first pose gets a tight prior. With ``optimizer='isam2'`` the graph is also kept in an
    iSAM2 instance that ``update()`` advances incrementally (e.g. after each accepted loop);
    ``optimize()`` then returns the iSAM2 estimate, else it runs a batch Levenberg-Marquardt
    (or GNC when ``robust_kernel='gnc'``).
    """

    def __init__(self, config: PoseGraphConfig | None = None):
        self.config = config or PoseGraphConfig()
        self._graph = gtsam.NonlinearFactorGraph()
        self._initial = gtsam.Values()
        self._edges: list[Edge] = []
        self._loop_factor_index: list[int] = []
        self._estimate: gtsam.Values | None = None
        self._isam: gtsam.ISAM2 | None = None
        self._isam_updates = 0
        self._pending_graph = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        if self.config.optimizer == "isam2":
            params = gtsam.ISAM2Params()
            params.setRelinearizeThreshold(0.01)
            params.relinearizeSkip = 1
            self._isam = gtsam.ISAM2(params)

    # -- building -------------------------------------------------------------------------------
    @property
    def n_poses(self) -> int:
        return int(self._initial.size())

    @property
    def edges(self) -> list[Edge]:
        return list(self._edges)

    @property
    def n_loops(self) -> int:
        return len(self._loop_factor_index)

    def initial_poses(self) -> np.ndarray:
        return np.array([_matrix(self._initial.atPose2(i)) for i in range(self.n_poses)]).reshape(-1, 3, 3)

    def _add_factor(self, factor) -> int:
        self._graph.add(factor)
        if self._isam is not None:
            self._pending_graph.add(factor)
        return self._graph.size() - 1

    def add_pose(self, initial: np.ndarray) -> int:
        """A new node with its initial guess (3x3); the first node also gets the prior."""
        key = self.n_poses
        p = _pose2(initial)
        self._initial.insert(key, p)
        if self._isam is not None:
            self._pending_values.insert(key, p)
        if key == 0:
            c = self.config
            noise = gtsam.noiseModel.Diagonal.Sigmas(
                np.array([c.prior_sigma_xy_m, c.prior_sigma_xy_m, np.deg2rad(c.prior_sigma_yaw_deg)]))
            self._add_factor(gtsam.PriorFactorPose2(0, p, noise))
        return key

    def odometry_sigmas(self, relative: np.ndarray) -> tuple[float, float, float]:
        """Sigmas of an odometry step, growing with its length."""
        c = self.config
        d = float(np.hypot(relative[0, 2], relative[1, 2]))
        s_xy = c.odom_sigma_xy_m + c.odom_sigma_xy_per_m * d
        s_yaw = np.deg2rad(c.odom_sigma_yaw_deg + c.odom_sigma_yaw_deg_per_m * d)
        return s_xy, s_xy, float(s_yaw)

    def add_odometry(self, i: int, j: int, relative: np.ndarray) -> None:
        """Odometry between nodes i and j: relative = inv(T_i) @ T_j (3x3)."""
        self._check_keys(i, j)
        sig = self.odometry_sigmas(relative)
        noise = gtsam.noiseModel.Diagonal.Sigmas(np.array(sig))
        self._add_factor(gtsam.BetweenFactorPose2(i, j, _pose2(relative), noise))
        self._edges.append(Edge(i, j, np.array(relative, float), sig, "odometry"))

    @property
    def kernel_width(self) -> float:
        c = self.config
        return DEFAULT_KERNEL_WIDTH[c.robust_kernel] if c.kernel_width is None else float(c.kernel_width)

    def _m_estimator(self):
        k, est = self.kernel_width, gtsam.noiseModel.mEstimator
        return {"cauchy": lambda: est.Cauchy.Create(k), "huber": lambda: est.Huber.Create(k),
                "dcs": lambda: est.DCS.Create(k)}.get(self.config.robust_kernel, lambda: None)()

    def _loop_noise(self, sig: tuple[float, float, float]):
        base = gtsam.noiseModel.Diagonal.Sigmas(np.array(sig))
        est = self._m_estimator()
        # 'none', and 'gnc' (GNC needs the plain Gaussian loss) keep the Gaussian
        return base if est is None else gtsam.noiseModel.Robust.Create(est, base)

    def add_loop(self, i: int, j: int, relative: np.ndarray, sigma_xy_m: float | None = None,
                 sigma_yaw_rad: float | None = None) -> int:
        """A loop factor between nodes i and j (relative = inv(T_i) @ T_j); returns its loop index."""
        self._check_keys(i, j)
        c = self.config
        sxy = c.loop_sigma_xy_m if sigma_xy_m is None else float(sigma_xy_m)
        syaw = np.deg2rad(c.loop_sigma_yaw_deg) if sigma_yaw_rad is None else float(sigma_yaw_rad)
        sig = (sxy, sxy, float(syaw))
        idx = self._add_factor(gtsam.BetweenFactorPose2(i, j, _pose2(relative), self._loop_noise(sig)))
        self._loop_factor_index.append(idx)
        self._edges.append(Edge(i, j, np.array(relative, float), sig, "loop"))
        return len(self._loop_factor_index) - 1

    def _check_keys(self, i: int, j: int) -> None:
        n = self.n_poses
        if not (0 <= i < n and 0 <= j < n) or i == j:
            raise ValueError(f"edge ({i}, {j}) needs two distinct existing nodes (have {n})")

    # -- solving --------------------------------------------------------------------------------
    def update(self) -> None:
        """iSAM2 only: fold the factors and nodes added since the last update into the estimate."""
        if self._isam is None:
            return
        self._isam.update(self._pending_graph, self._pending_values)
        self._isam_updates += 1
        self._pending_graph = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        self._estimate = None

    def optimize(self) -> OptimizationResult:
        """Solve the whole graph (batch LM / GNC, or the final iSAM2 estimate)."""
        if self.n_poses == 0:
            return OptimizationResult(np.zeros((0, 3, 3)), 0.0, 0.0, 0, 0.0, np.zeros(0), np.zeros(0))
        t0 = time.perf_counter()
        initial_error = float(self._graph.error(self._initial))
        weights = None
        if self._isam is not None:
            values, iterations = self._solve_isam2()
        elif self.config.robust_kernel == "gnc" and self.n_loops:
            values, iterations, weights = self._solve_gnc()
        else:
            values, iterations = self._solve_lm()
        self._estimate = values
        poses = np.array([_matrix(values.atPose2(i)) for i in range(self.n_poses)])
        if weights is None:
            weights = np.ones(self.n_loops) if self.config.robust_kernel == "gnc" else self.loop_kernel_weights(poses)
        result = OptimizationResult(poses, initial_error, float(self._graph.error(values)), iterations,
                                    time.perf_counter() - t0, self.loop_residuals(poses), weights)
        log.debug("pose graph: %d nodes, %d loops, error %.3g -> %.3g in %.3f s", self.n_poses,
                  self.n_loops, result.initial_error, result.final_error, result.time_s)
        return result

    def _lm_params(self) -> gtsam.LevenbergMarquardtParams:
        lm = gtsam.LevenbergMarquardtParams()
        lm.setMaxIterations(self.config.max_iterations)
        lm.setRelativeErrorTol(self.config.relative_error_tol)
        return lm

    def _solve_isam2(self) -> tuple[gtsam.Values, int]:
        """The iSAM2 estimate after folding in the rest and a few extra relinearisation steps."""
        self.update()
        for _ in range(3):  # a few extra relinearisation steps after the last loop
            self._isam.update()
            self._isam_updates += 1
        return self._isam.calculateEstimate(), self._isam_updates

    def _solve_gnc(self) -> tuple[gtsam.Values, int, np.ndarray]:
        """Graduated non-convexity (TLS) over the Gaussian loop factors; the odometry and the prior are
        known inliers. Returns the values, GNC's outer iterations and the loops' inlier weights."""
        params = gtsam.GncLMParams(self._lm_params())
        params.setLossType(gtsam.GncLossType.TLS)
        params.setVerbosityGNC(gtsam.GncLMParams.Verbosity.SUMMARY)  # its iteration count (below)
        loops = set(self._loop_factor_index)
        params.setKnownInliers([k for k in range(self._graph.size()) if k not in loops])
        opt = gtsam.GncLMOptimizer(self._graph, self._initial, params)
        # a loop is an inlier while its whitened residual is within kernel_width^2 * dof of chi2
        opt.setInlierCostThresholds(0.5 * 3.0 * self.kernel_width ** 2)  # chi2 of 3 dof
        values, summary = _with_stdout_captured(opt.optimize)
        w = np.asarray(opt.getWeights())
        weights = w[self._loop_factor_index] if len(w) == self._graph.size() else np.ones(self.n_loops)
        return values, gnc_iterations(summary, params.maxIterations), weights

    def _solve_lm(self) -> tuple[gtsam.Values, int]:
        opt = gtsam.LevenbergMarquardtOptimizer(self._graph, self._initial, self._lm_params())
        values = opt.optimize()
        return values, int(opt.iterations())

    def _whitened_loop_errors(self, poses: np.ndarray) -> np.ndarray:
        out = []
        for e in self._edges:
            if e.kind != "loop":
                continue
            err = se2_params(relative_pose(e.relative, relative_pose(poses[e.i], poses[e.j])))
            err[2] = wrap_angle(err[2])
            out.append(err / np.asarray(e.sigmas))
        return np.array(out).reshape(-1, 3)

    def loop_residuals(self, poses: np.ndarray) -> np.ndarray:
        """Each loop's disagreement with the given poses, in sigmas (max over x, y, yaw)."""
        return np.abs(self._whitened_loop_errors(poses)).max(axis=1, initial=0.0)

    def loop_kernel_weights(self, poses: np.ndarray) -> np.ndarray:
        """The robust kernel's weight of each loop at the given poses (1 = fully trusted)."""
        est = self._m_estimator()
        norms = np.linalg.norm(self._whitened_loop_errors(poses), axis=1)
        if est is None:
            return np.ones(len(norms))
        return np.array([float(est.weight(float(r))) for r in norms])

    # -- export ---------------------------------------------------------------------------------
    def g2o_records(self, poses: np.ndarray | None = None) -> list[tuple]:
        """The graph as g2o records: ('VERTEX_SE2', id, x, y, th) and ('EDGE_SE2', i, j, dx, dy, dth,
        I11, I12, I13, I22, I23, I33) with the information matrix diag(1/sigma^2); then ('FIX', 0)."""
        poses = self.initial_poses() if poses is None else np.asarray(poses)
        records: list[tuple] = []
        for k, p in enumerate(se2_params(poses)):
            records.append(("VERTEX_SE2", k, float(p[0]), float(p[1]), float(p[2])))
        for e in self._edges:
            dx, dy, dth = se2_params(e.relative)
            ix, iy, ith = (1.0 / s ** 2 for s in e.sigmas)
            records.append(("EDGE_SE2", e.i, e.j, float(dx), float(dy), float(dth), ix, 0.0, 0.0, iy, 0.0, ith))
        if poses.shape[0]:
            records.append(("FIX", 0))
        return records

    def to_g2o(self, poses: np.ndarray | None = None) -> str:
        """g2o text of ``g2o_records`` (one record per line)."""
        lines = []
        for r in self.g2o_records(poses):
            lines.append(" ".join(v if isinstance(v, str) else (str(v) if isinstance(v, int) else f"{v:.9g}")
                                  for v in r))
        return "\n".join(lines) + ("\n" if lines else "")


_T = TypeVar("_T")


def _with_stdout_captured(fn: Callable[[], _T]) -> tuple[_T, str]:
    """Run ``fn`` with the process's standard output (file descriptor 1, where gtsam's C++ code
    prints) going to a temporary file; returns its result and what it printed."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no standard output to redirect
        return fn(), ""
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 1)
        try:
            out = fn()
        finally:
            os.dup2(saved, 1)
            os.close(saved)
        tmp.seek(0)
        return out, tmp.read().decode(errors="replace")


def gnc_iterations(summary: str, max_iterations: int) -> int:
    """GNC's outer iterations from its SUMMARY print-out (gtsam exposes no count): 0 when it stopped
    before the first (every residual already small); else the last iteration's index, plus one when
    it stopped on convergence rather than at ``max_iterations``."""
    found = re.search(r"final iterations:\s*(\d+)", summary)
    if found is None:
        return 0
    last = int(found.group(1))
    return min(last + 1, max_iterations) if re.search(r"onverge(d|nce)\s*=\s*true", summary) else last


def chain_graph(poses: np.ndarray, config: PoseGraphConfig | None = None) -> PoseGraph:
    """A graph with one node per pose and odometry factors between consecutive poses."""
    graph = PoseGraph(config)
    poses = np.asarray(poses, float)
    for k, p in enumerate(poses):
        graph.add_pose(p)
        if k:
            graph.add_odometry(k - 1, k, relative_pose(poses[k - 1], p))
    return graph
