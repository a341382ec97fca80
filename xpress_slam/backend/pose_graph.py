"""A small planar pose graph over gtsam: Pose2 nodes, odometry and robust loop factors, LM or iSAM2.

Pure maths, no files: ``g2o_records`` / ``to_g2o`` give the graph as g2o text for a writer in
``xpress_slam.io``. Poses go in and come out as 3x3 SE(2) matrices (``xpress_slam.geometry``), so
nothing outside this module sees gtsam types.

Noise: a factor carries a 3x3 covariance in gtsam Pose2's local coordinates: a loop's from its
registration (``xpress_slam.covariance``); an odometry step without one has sigma ``s0 + s1 * d``
(translation and yaw alike) for a step of length ``d``, so a long step is trusted less than a short
one. Loop factors carry a robust kernel (Cauchy by default; Huber, DCS, or graduated non-convexity
with a truncated quadratic) so that one wrong loop cannot pull the whole trajectory. After the
solve, gtsam's Marginals give each pose's marginal covariance.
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

PRIOR_SIGMA_XY_M = 0.01
"""Prior on the first pose, translation (m): it holds the graph's frame."""
PRIOR_SIGMA_YAW_DEG = 0.01
"""Prior on the first pose, yaw."""
ODOM_SIGMA_XY_M = 0.5
"""Odometry noise of a step without a covariance of its own (``odometry_sigmas``): this constant (m) ..."""
ODOM_SIGMA_XY_PER_M = 0.02
"""... plus this share of the step's length (radar odometry drifts 1-2 %)."""
ODOM_SIGMA_YAW_DEG = 0.05
"""Odometry yaw noise of a step: this constant ..."""
ODOM_SIGMA_YAW_DEG_PER_M = 0.002
"""... plus this per metre of the step."""
LOOP_SIGMA_XY_M = 3.0
"""Fixed loop factor noise, translation (ICP: about a radar pixel): ``loop_covariance: fixed`` and loops
without a registration covariance."""
LOOP_SIGMA_YAW_DEG = 0.5
"""Fixed loop factor noise, yaw."""
MARGINALS = True
"""Each optimised pose's marginal covariance is computed (optimized_covariance.csv)."""
MAX_ITERATIONS = 100
"""Iterations of the batch Levenberg-Marquardt solve."""
RELATIVE_ERROR_TOL = 1e-6
"""The batch solve stops when the error changes by less than this (relative)."""

DEFAULT_KERNEL_WIDTH = {"cauchy": 5.0, "huber": 3.0, "dcs": 100.0, "gnc": 5.0, "none": 1.0}
"""Per kernel, its parameter on the whitened residual: a width that lets a correct loop through a drift of tens
of sigmas (tests/test_pose_graph). Cauchy 5, Huber 3 sigmas; DCS phi 100 on the squared residual; GNC: inlier
within 5 sigmas."""


def _pose2(m: np.ndarray) -> gtsam.Pose2:
    x, y, yaw = se2_params(m)
    return gtsam.Pose2(float(x), float(y), float(yaw))


def _matrix(p: gtsam.Pose2) -> np.ndarray:
    return se2(p.x(), p.y(), p.theta())


@dataclass(frozen=True)
class Edge:
    """One between-factor: the pose of ``j`` seen from ``i`` with its covariance."""

    i: int
    j: int
    relative: np.ndarray
    """3x3 SE(2) measurement, inv(T_i) @ T_j."""
    covariance: np.ndarray
    """3x3 covariance of (x m, y m, yaw rad) in the measurement's local coordinates (gtsam Pose2's)."""
    kind: str
    """'odometry' or 'loop'."""

    @property
    def sigmas(self) -> tuple[float, float, float]:
        """Standard deviations of (x m, y m, yaw rad)."""
        s = np.sqrt(np.diag(self.covariance))
        return float(s[0]), float(s[1]), float(s[2])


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
    """Per loop factor: its residual after optimisation in units of its own covariance (the largest
    whitened component; for a diagonal covariance the max over x, y, yaw in sigmas)."""
    loop_weights: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """GNC inlier weights of the loop factors (1 = inlier), or ones for other kernels."""
    covariances: np.ndarray | None = None
    """(N, 3, 3) marginal covariance of each optimised pose, (x, y, yaw) in the pose's local coordinates
    (gtsam Pose2's), the first pose held by its prior; None when ``MARGINALS`` is off or gtsam
    could not compute them. ``covariance.covariance_to_world`` carries them into the poses' frame."""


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
            noise = gtsam.noiseModel.Diagonal.Sigmas(
                np.array([PRIOR_SIGMA_XY_M, PRIOR_SIGMA_XY_M, np.deg2rad(PRIOR_SIGMA_YAW_DEG)]))
            self._add_factor(gtsam.PriorFactorPose2(0, p, noise))
        return key

    def odometry_sigmas(self, relative: np.ndarray) -> tuple[float, float, float]:
        """Sigmas of an odometry step without a covariance of its own, growing with its length."""
        d = float(np.hypot(relative[0, 2], relative[1, 2]))
        s_xy = ODOM_SIGMA_XY_M + ODOM_SIGMA_XY_PER_M * d
        s_yaw = np.deg2rad(ODOM_SIGMA_YAW_DEG + ODOM_SIGMA_YAW_DEG_PER_M * d)
        return s_xy, s_xy, float(s_yaw)

    def _between(self, i: int, j: int, relative: np.ndarray, sigmas: tuple[float, float, float],
                 covariance: np.ndarray | None, kind: str) -> int:
        """A between-factor with the given covariance (None: the diagonal of ``sigmas``); returns its index."""
        n = self.n_poses
        if not (0 <= i < n and 0 <= j < n) or i == j:
            raise ValueError(f"edge ({i}, {j}) needs two distinct existing nodes (have {n})")
        if covariance is None:
            cov = np.diag(np.square(sigmas))
            noise = gtsam.noiseModel.Diagonal.Sigmas(np.array(sigmas, float))
        else:
            cov = _checked_covariance(covariance, i, j)
            noise = gtsam.noiseModel.Gaussian.Covariance(cov)
        if kind == "loop":
            est = _m_estimator(self.config.robust_kernel, self.kernel_width)
            # 'none', and 'gnc' (GNC needs the plain Gaussian loss) keep the Gaussian
            noise = noise if est is None else gtsam.noiseModel.Robust.Create(est, noise)
        idx = self._add_factor(gtsam.BetweenFactorPose2(i, j, _pose2(relative), noise))
        self._edges.append(Edge(i, j, np.array(relative, float), cov, kind))
        return idx

    def add_odometry(self, i: int, j: int, relative: np.ndarray, covariance: np.ndarray | None = None) -> None:
        """Odometry between nodes i and j: relative = inv(T_i) @ T_j (3x3); ``covariance`` (3x3, the
        step's, in its local coordinates), None = ``odometry_sigmas``."""
        self._between(i, j, relative, self.odometry_sigmas(relative), covariance, "odometry")

    @property
    def kernel_width(self) -> float:
        return DEFAULT_KERNEL_WIDTH[self.config.robust_kernel]

    def add_loop(self, i: int, j: int, relative: np.ndarray, sigma_xy_m: float | None = None,
                 sigma_yaw_rad: float | None = None, covariance: np.ndarray | None = None) -> int:
        """A loop factor between nodes i and j (relative = inv(T_i) @ T_j); returns its loop index.

        ``covariance`` (3x3, from the loop's registration) is used unless ``loop_covariance`` is
        'fixed'; without it the sigmas given, or ``LOOP_SIGMA_XY_M`` / ``LOOP_SIGMA_YAW_DEG``."""
        sxy = LOOP_SIGMA_XY_M if sigma_xy_m is None else float(sigma_xy_m)
        syaw = np.deg2rad(LOOP_SIGMA_YAW_DEG) if sigma_yaw_rad is None else float(sigma_yaw_rad)
        use = covariance if self.config.loop_covariance == "registration" else None
        idx = self._between(i, j, relative, (sxy, sxy, float(syaw)), use, "loop")
        self._loop_factor_index.append(idx)
        return len(self._loop_factor_index) - 1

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
        """Solve the whole graph (batch LM / GNC, or the final iSAM2 estimate); with
        ``MARGINALS`` each pose's marginal covariance too."""
        if self.n_poses == 0:
            return OptimizationResult(np.zeros((0, 3, 3)), 0.0, 0.0, 0, 0.0, np.zeros(0), np.zeros(0))
        t0 = time.perf_counter()
        initial_error = float(self._graph.error(self._initial))
        weights = None
        if self._isam is not None:
            values, iterations = self._solve_isam2()
        elif self.config.robust_kernel == "gnc" and self.n_loops:
            values, iterations, weights = _solve_gnc(self._graph, self._initial, self._loop_factor_index,
                                                     self.config, self.kernel_width)
        else:
            values, iterations = _solve_lm(self._graph, self._initial, self.config)
        self._estimate = values
        poses = np.array([_matrix(values.atPose2(i)) for i in range(self.n_poses)])
        if weights is None:
            weights = np.ones(self.n_loops) if self.config.robust_kernel == "gnc" else self.loop_kernel_weights(poses)
        covariances = self._marginals(values, weights) if MARGINALS else None
        result = OptimizationResult(poses, initial_error, float(self._graph.error(values)), iterations,
                                    time.perf_counter() - t0, self.loop_residuals(poses), weights, covariances)
        log.debug("pose graph: %d nodes, %d loops, error %.3g -> %.3g in %.3f s", self.n_poses,
                  self.n_loops, result.initial_error, result.final_error, result.time_s)
        return result

    def _solve_isam2(self) -> tuple[gtsam.Values, int]:
        """The iSAM2 estimate after folding in the rest and a few extra relinearisation steps."""
        self.update()
        for _ in range(3):  # a few extra relinearisation steps after the last loop
            self._isam.update()
            self._isam_updates += 1
        return self._isam.calculateEstimate(), self._isam_updates

    def _marginals(self, values: gtsam.Values, loop_weights: np.ndarray) -> np.ndarray | None:
        """(N, 3, 3) marginal covariance of every pose at ``values`` (gtsam Marginals; the robust kernels'
        weights at ``values`` are part of the linearisation; GNC's outliers, weight < 0.5, are left out)."""
        graph = self._graph
        if self.config.robust_kernel == "gnc" and self.n_loops and self._isam is None:
            dropped = {k for k, w in zip(self._loop_factor_index, loop_weights) if w < 0.5}
            graph = gtsam.NonlinearFactorGraph()
            for k in range(self._graph.size()):
                if k not in dropped:
                    graph.add(self._graph.at(k))
        try:
            marginals = gtsam.Marginals(graph, values)
            return np.array([marginals.marginalCovariance(k) for k in range(self.n_poses)])
        except RuntimeError as exc:  # an indeterminate system (gtsam says which variable)
            log.warning("pose graph: no marginal covariances (%s)", exc)
            return None

    def loop_residuals(self, poses: np.ndarray) -> np.ndarray:
        """Each loop's disagreement with the given poses in units of its covariance (the largest whitened
        component; for a diagonal covariance the max over x, y, yaw in sigmas)."""
        return np.abs(_whitened_loop_errors(self._edges, poses)).max(axis=1, initial=0.0)

    def loop_kernel_weights(self, poses: np.ndarray) -> np.ndarray:
        """The robust kernel's weight of each loop at the given poses (1 = fully trusted)."""
        est = _m_estimator(self.config.robust_kernel, self.kernel_width)
        norms = np.linalg.norm(_whitened_loop_errors(self._edges, poses), axis=1)
        if est is None:
            return np.ones(len(norms))
        return np.array([float(est.weight(float(r))) for r in norms])

    # -- export ---------------------------------------------------------------------------------
    def g2o_records(self, poses: np.ndarray | None = None) -> list[tuple]:
        """The graph as g2o records: ('VERTEX_SE2', id, x, y, th) and ('EDGE_SE2', i, j, dx, dy, dth,
        I11, I12, I13, I22, I23, I33) with the information matrix (the inverse covariance, upper
        triangle); then ('FIX', 0)."""
        poses = self.initial_poses() if poses is None else np.asarray(poses)
        records: list[tuple] = []
        for k, p in enumerate(se2_params(poses)):
            records.append(("VERTEX_SE2", k, float(p[0]), float(p[1]), float(p[2])))
        for e in self._edges:
            dx, dy, dth = se2_params(e.relative)
            info = np.linalg.inv(e.covariance)
            records.append(("EDGE_SE2", e.i, e.j, float(dx), float(dy), float(dth),
                            *(float(info[a, b]) for a, b in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)))))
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


def _checked_covariance(covariance: np.ndarray, i: int, j: int) -> np.ndarray:
    """A factor's 3x3 covariance, symmetric; a ValueError naming the edge if it is not positive definite."""
    cov = np.asarray(covariance, float)
    if cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
        raise ValueError(f"edge ({i}, {j}): covariance must be a finite 3x3 matrix, got shape {cov.shape}")
    cov = 0.5 * (cov + cov.T)
    if np.linalg.eigvalsh(cov)[0] <= 0:
        raise ValueError(f"edge ({i}, {j}): covariance is not positive definite")
    return cov


def _m_estimator(kernel: str, width: float):
    est = gtsam.noiseModel.mEstimator
    return {"cauchy": lambda: est.Cauchy.Create(width), "huber": lambda: est.Huber.Create(width),
            "dcs": lambda: est.DCS.Create(width)}.get(kernel, lambda: None)()


def _whitened_loop_errors(edges: list[Edge], poses: np.ndarray) -> np.ndarray:
    """(n_loops, 3) each loop's error at ``poses`` whitened by its covariance (L^-1 e, L L^T = covariance)."""
    out = []
    for e in edges:
        if e.kind != "loop":
            continue
        err = se2_params(relative_pose(e.relative, relative_pose(poses[e.i], poses[e.j])))
        err[2] = wrap_angle(err[2])
        out.append(np.linalg.solve(np.linalg.cholesky(e.covariance), err))
    return np.array(out).reshape(-1, 3)


def _lm_params() -> gtsam.LevenbergMarquardtParams:
    lm = gtsam.LevenbergMarquardtParams()
    lm.setMaxIterations(MAX_ITERATIONS)
    lm.setRelativeErrorTol(RELATIVE_ERROR_TOL)
    return lm


def _solve_lm(graph: gtsam.NonlinearFactorGraph, initial: gtsam.Values,
              config: PoseGraphConfig) -> tuple[gtsam.Values, int]:
    opt = gtsam.LevenbergMarquardtOptimizer(graph, initial, _lm_params())
    values = opt.optimize()
    return values, int(opt.iterations())


def _solve_gnc(graph: gtsam.NonlinearFactorGraph, initial: gtsam.Values, loop_factors: list[int],
               config: PoseGraphConfig, kernel_width: float) -> tuple[gtsam.Values, int, np.ndarray]:
    """Graduated non-convexity (TLS) over the Gaussian loop factors; the odometry and the prior are
    known inliers. Returns the values, GNC's outer iterations and the loops' inlier weights."""
    params = gtsam.GncLMParams(_lm_params())
    params.setLossType(gtsam.GncLossType.TLS)
    params.setVerbosityGNC(gtsam.GncLMParams.Verbosity.SUMMARY)  # its iteration count (below)
    loops = set(loop_factors)
    params.setKnownInliers([k for k in range(graph.size()) if k not in loops])
    opt = gtsam.GncLMOptimizer(graph, initial, params)
    # a loop is an inlier while its whitened residual is within kernel_width^2 * dof of chi2
    opt.setInlierCostThresholds(0.5 * 3.0 * kernel_width ** 2)  # chi2 of 3 dof
    values, summary = _with_stdout_captured(opt.optimize)
    w = np.asarray(opt.getWeights())
    weights = w[loop_factors] if len(w) == graph.size() else np.ones(len(loop_factors))
    return values, gnc_iterations(summary, params.maxIterations), weights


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
