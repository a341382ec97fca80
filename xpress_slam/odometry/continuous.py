"""Continuous-time registration of one antenna turn against a local map, in SE(2). Pure functions.

A turn's spokes are swept over seconds while the ship moves, so a turn has no single pose. Here a
turn is described by its pose ``T`` at the frame's stamp and its twist ``xi`` (vx, vy, omega) over one
turn in the vessel frame at the stamp: the spoke swept ``s`` turns after the stamp
(``RadarSettings.spoke_time_turns``) was seen from ``T exp(s xi)``, so its point ``p`` lies at
``T exp(s xi) p`` in the world. Both are solved together (6 unknowns) by Gauss-Newton against the
map's points, as CT-ICP solves a scan's begin and end poses:

* correspondences: the nearest map point within 3 sigma (KISS-ICP's rule), searched again at every
  iteration;
* robust kernel: KISS-ICP's Geman-McClure (``robust_weight``), sigma from its adaptive threshold;
* a motion prior, weak where the points constrain the turn and decisive where they do not (along a
  straight coast, in open water): the pose stays near the prediction (``MotionPrior.pose``) and the
  twist near the motion between the previous stamp and this one, scaled to one turn.

The points then enter the map at their own spoke's pose (``TurnEstimate.points``: moved to the vessel
frame at the stamp), which replaces deskewing by an assumed constant velocity before registering.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import se2_inverse
from .deskew import se2_exp, se2_exp_many, se2_log

CORRESPONDENCE_SIGMAS = 3.0
"""A map point farther than this many kernel sigmas from a moved point is no correspondence (KISS-ICP)."""

MIN_CORRESPONDENCES = 10

NORMAL_NEIGHBOURS = 6
"""A point's normal comes from the principal axes of it and its nearest neighbours in the same turn."""

MIN_LINEARITY = 0.7
"""A point is line-like (a coastline) when 1 - smallest / largest principal variance exceeds this; others
(a buoy, a vessel, a corner) keep point-to-point."""

ALONG_LINE_WEIGHT = 0.05
"""A line-like point's information along its line, relative to across it: it may slide along the coast
(point-to-line) but not freely, so a straight coast alone still leaves the along-track motion weakly held."""
"""Fewer matched points: the iteration keeps the prior's answer (nothing to register against)."""


@dataclass(frozen=True)
class MotionPrior:
    """What the turn is expected to be before its points are seen, with the weight of that belief."""

    pose: np.ndarray
    """3x3 SE(2) predicted world pose at the stamp (also the initial guess)."""
    pose_sigma: np.ndarray
    """(3,) sigmas of the pose prior (m, m, rad), in the vessel frame."""
    previous_pose: np.ndarray | None
    """3x3 world pose of the previous turn's stamp (None: no twist prior from it)."""
    turns_since_previous: float
    """Time from the previous stamp to this one, in antenna turns."""
    twist: np.ndarray
    """(3,) initial guess of the twist over one turn (vx, vy, omega; m, m, rad per turn)."""
    twist_sigma: np.ndarray
    """(3,) sigmas of the twist's agreement with the motion since the previous stamp (per turn)."""


@dataclass
class TurnEstimate:
    """The registration of one turn."""

    pose: np.ndarray
    """3x3 SE(2) world pose at the stamp."""
    twist: np.ndarray
    """(3,) motion over one turn (vx, vy, omega) in the vessel frame at the stamp."""
    points: np.ndarray
    """(N, 2) the turn's points moved to the vessel frame at the stamp by their spoke's pose."""
    n_matched: int
    """Points with a map point within the correspondence distance at the solution."""
    residual_m: float
    """Robust RMS distance of the matched points to their map points (m)."""
    information: np.ndarray
    """(6, 6) Gauss-Newton information of (pose, twist) from the points alone, in sigma units (the data's
    constraint per direction: a near-zero eigenvalue is a direction the points leave open)."""
    iterations: int


class MapIndex:
    """A nearest-neighbour index over the local map's points (N, 2) in the world frame."""

    def __init__(self, points_xy: np.ndarray):
        self.points = np.asarray(points_xy, float).reshape(-1, 2)
        self._tree = cKDTree(self.points) if len(self.points) else None

    def __len__(self) -> int:
        return len(self.points)

    def nearest(self, query_xy: np.ndarray, max_distance_m: float) -> tuple[np.ndarray, np.ndarray]:
        """(mask of query points with a map point within ``max_distance_m``, those map points)."""
        if self._tree is None or len(query_xy) == 0:
            return np.zeros(len(query_xy), bool), np.zeros((0, 2))
        dist, idx = self._tree.query(query_xy, k=1, distance_upper_bound=max_distance_m, workers=1)
        found = np.isfinite(dist)
        return found, self.points[idx[found]]


def robust_weight(residual2_m2: np.ndarray, sigma_m: float) -> np.ndarray:
    """KISS-ICP's Geman-McClure weight of squared residuals, ``k^2 / (k + r^2)^2`` with ``k = sigma`` (KISS-ICP
    compares the kernel with the squared residual, so its scale is sqrt(sigma) metres), here divided by
    ``k`` to make it an information (1/m^2) beside the motion prior's."""
    return sigma_m / np.square(sigma_m + residual2_m2)


@dataclass
class OrientedPoints:
    """A turn's points with, per point, the directions of its information: ``normal`` (N, 2) unit normals
    in the vessel frame and ``along`` (N,) the square root of the weight along the line (1: point-to-point)."""

    normal: np.ndarray
    along: np.ndarray


def oriented_points(points: np.ndarray, max_neighbour_m: float) -> OrientedPoints:
    """Normals of a turn's points from their nearest neighbours (within ``max_neighbour_m``) in the turn."""
    points = np.asarray(points, float).reshape(-1, 2)
    n = len(points)
    normal, along = np.tile([1.0, 0.0], (n, 1)), np.ones(n)
    if n <= NORMAL_NEIGHBOURS:
        return OrientedPoints(normal, along)
    dist, idx = cKDTree(points).query(points, k=NORMAL_NEIGHBOURS + 1, workers=1)
    near = points[np.minimum(idx, n - 1)]
    ok = (dist <= max_neighbour_m)
    counts = ok.sum(axis=1)
    weights = ok / np.maximum(counts, 1)[:, None]
    mean = np.einsum("nk,nkd->nd", weights, near)
    d = near - mean[:, None, :]
    cov = np.einsum("nk,nki,nkj->nij", weights, d, d)
    eigval, eigvec = np.linalg.eigh(cov)  # ascending: the normal is the first eigenvector
    linear = (counts >= 3) & (1.0 - eigval[:, 0] / np.maximum(eigval[:, 1], 1e-12) > MIN_LINEARITY)
    normal[linear] = eigvec[linear, :, 0]
    along[linear] = np.sqrt(ALONG_LINE_WEIGHT)
    return OrientedPoints(normal, along)


def points_at_stamp(points: np.ndarray, time_turns: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """(N, 2) points seen ``time_turns`` after the stamp, moved to the vessel frame at the stamp."""
    c, s, t = se2_exp_many(np.asarray(time_turns, float)[:, None] * np.asarray(twist, float)[None, :])
    x, y = points[:, 0], points[:, 1]
    return np.stack([c * x - s * y + t[:, 0], s * x + c * y + t[:, 1]], axis=-1)


def _jacobians(points: np.ndarray, time_turns: np.ndarray, twist: np.ndarray,
               pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 2) and their Jacobians (N, 2, 6) with respect to (pose's local increment, twist)."""
    c, s, t = se2_exp_many(time_turns[:, None] * twist[None, :])
    x, y = points[:, 0], points[:, 1]
    u = np.stack([c * x - s * y + t[:, 0], s * x + c * y + t[:, 1]], axis=-1)  # at the stamp
    rot = pose[:2, :2]
    world = u @ rot.T + pose[:2, 2]
    jac = np.empty((len(points), 2, 6))
    # pose increment T exp(d): d(T u)/dd = R [I | (-u_y, u_x)]
    jac[:, :, 0] = rot[:, 0]
    jac[:, :, 1] = rot[:, 1]
    jac[:, :, 2] = np.stack([-u[:, 1], u[:, 0]], axis=-1) @ rot.T
    # twist increment (first order in s xi): d(T exp(s xi) p)/dxi = s R R_s [I | (-p_y, p_x)]
    rs_x = np.stack([c, s], axis=-1)  # R_s's first column, per point
    rs_y = np.stack([-s, c], axis=-1)
    jac[:, :, 3] = time_turns[:, None] * (rs_x @ rot.T)
    jac[:, :, 4] = time_turns[:, None] * (rs_y @ rot.T)
    jp = -y[:, None] * rs_x + x[:, None] * rs_y
    jac[:, :, 5] = time_turns[:, None] * (jp @ rot.T)
    return world, jac


def _whitened(r: np.ndarray, jac: np.ndarray, twist: np.ndarray, time_turns: np.ndarray, pose: np.ndarray,
              normal: np.ndarray, along: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Residuals (n, 2) and Jacobians (n, 2, 6) in each point's (normal, tangent) frame in the world, the
    tangent row scaled by ``along``."""
    theta = pose_yaw(pose) + time_turns * twist[2]
    c, s = np.cos(theta), np.sin(theta)
    nx, ny = c * normal[:, 0] - s * normal[:, 1], s * normal[:, 0] + c * normal[:, 1]
    basis = np.stack([np.stack([nx, ny], -1), along[:, None] * np.stack([-ny, nx], -1)], axis=1)  # (n, 2, 2)
    return np.einsum("nij,nj->ni", basis, r), np.einsum("nij,njk->nik", basis, jac)


def pose_yaw(pose: np.ndarray) -> float:
    return float(np.arctan2(pose[1, 0], pose[0, 0]))


def _prior_terms(prior: MotionPrior, pose: np.ndarray, twist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(6, 6) information and (6,) gradient of the motion prior at (pose, twist)."""
    h, g = np.zeros((6, 6)), np.zeros(6)
    r_pose = se2_log(se2_inverse(prior.pose) @ pose)
    w_pose = 1.0 / np.square(prior.pose_sigma)
    h[:3, :3] += np.diag(w_pose)
    g[:3] += w_pose * r_pose
    if prior.previous_pose is not None and prior.turns_since_previous > 0:
        scale = 1.0 / prior.turns_since_previous
        r_twist = twist - scale * se2_log(se2_inverse(prior.previous_pose) @ pose)
        w_twist = 1.0 / np.square(prior.twist_sigma)
        jac = np.hstack([-scale * np.eye(3), np.eye(3)])  # d r_twist / d(pose increment, twist), first order
        h += jac.T @ (w_twist[:, None] * jac)
        g += jac.T @ (w_twist * r_twist)
    return h, g


def register_turn(points: np.ndarray, time_turns: np.ndarray, target: MapIndex, prior: MotionPrior,
                  sigma_m: float, max_iterations: int = 50, tolerance: float = 1e-4,
                  oriented: OrientedPoints | None = None, start: np.ndarray | None = None) -> TurnEstimate:
    """The pose at the stamp and the twist over the turn of ``points`` (N, 2, vessel frame, each seen
    ``time_turns`` after the stamp) against the map ``target``, from the prior's guess; with ``oriented``
    a line-like point's residual counts mostly across its line (point-to-line), else point-to-point;
    ``start`` (3x3) starts the iterations at another pose than the prior's."""
    points = np.asarray(points, float).reshape(-1, 2)
    time_turns = np.asarray(time_turns, float).reshape(-1)
    pose = np.array(prior.pose if start is None else start, float)
    twist = np.array(prior.twist, float)
    max_distance = CORRESPONDENCE_SIGMAS * sigma_m
    info_data = np.zeros((6, 6))
    n_matched, residual, iterations = 0, float("nan"), 0
    for iterations in range(1, max_iterations + 1):
        world, jac = _jacobians(points, time_turns, twist, pose)
        found, matched = target.nearest(world, max_distance)
        h, g = _prior_terms(prior, pose, twist)
        n_matched = int(found.sum())
        if n_matched >= MIN_CORRESPONDENCES:
            r, jf = world[found] - matched, jac[found]
            if oriented is not None:  # rows across and along each point's line, the latter down-weighted
                r, jf = _whitened(r, jf, twist, time_turns[found], pose, oriented.normal[found],
                                  oriented.along[found])
            r2 = np.einsum("ij,ij->i", r, r)
            w = robust_weight(r2, sigma_m)
            jf = jf.reshape(-1, 6)  # (2n, 6): the two rows of each point
            wf = np.repeat(w, 2)
            info_data = jf.T @ (wf[:, None] * jf)
            h = h + info_data
            g = g + jf.T @ (wf * r.reshape(-1))
            residual = float(np.sqrt(np.sum(w * r2) / np.sum(w) if np.sum(w) > 0 else np.nan))
        delta = -np.linalg.solve(h, g)
        pose = pose @ se2_exp(delta[:3])
        twist = twist + delta[3:]
        if np.linalg.norm(delta) < tolerance:  # KISS-ICP's rule, on the whole update (m and rad)
            break
    return TurnEstimate(pose, twist, points_at_stamp(points, time_turns, twist), n_matched, residual, info_data,
                        iterations)


def twist_between(previous_pose: np.ndarray, pose: np.ndarray, turns: float) -> np.ndarray:
    """The constant twist over one turn that carries ``previous_pose`` to ``pose`` in ``turns`` turns."""
    if turns <= 0:
        return np.zeros(3)
    return se2_log(se2_inverse(previous_pose) @ pose) / turns


