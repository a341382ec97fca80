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
                  start: np.ndarray | None = None) -> TurnEstimate:
    """The pose at the stamp and the twist over the turn of ``points`` (N, 2, vessel frame, each seen
    ``time_turns`` after the stamp) against the map ``target``, point-to-point, from the prior's guess;
    ``start`` (3x3) starts the iterations at another pose than the prior's."""
    points = np.asarray(points, float).reshape(-1, 2)
    time_turns = np.asarray(time_turns, float).reshape(-1)
    pose = np.array(prior.pose if start is None else start, float)
    twist = np.array(prior.twist, float)
    iterations = 0
    for iterations in range(1, max_iterations + 1):
        fit = data_terms(points, time_turns, target, pose, twist, sigma_m)
        h, g = _prior_terms(prior, pose, twist)
        delta = -np.linalg.solve(h + fit.information, g + fit.gradient)
        pose = pose @ se2_exp(delta[:3])
        twist = twist + delta[3:]
        if np.linalg.norm(delta) < tolerance:  # KISS-ICP's rule, on the whole update (m and rad)
            break
    fit = data_terms(points, time_turns, target, pose, twist, sigma_m)  # the matches at the solution
    return TurnEstimate(pose, twist, points_at_stamp(points, time_turns, twist), fit.n_matched, fit.residual_m,
                        fit.information, iterations)


@dataclass
class DataTerms:
    """The points' part of the registration's linear system at one (pose, twist)."""

    information: np.ndarray
    """(6, 6) Gauss-Newton information (1/m^2 in the kernel's units)."""
    gradient: np.ndarray
    n_matched: int
    residual_m: float
    """Robust RMS distance of the matched points to their map points."""


def data_terms(points: np.ndarray, time_turns: np.ndarray, target: MapIndex, pose: np.ndarray, twist: np.ndarray,
               sigma_m: float) -> DataTerms:
    """The points' matches against the map at (pose, twist) and their linear system (nothing below
    ``MIN_CORRESPONDENCES`` matches: no information)."""
    world, jac = _jacobians(points, time_turns, twist, pose)
    found, matched = target.nearest(world, CORRESPONDENCE_SIGMAS * sigma_m)
    n_matched = int(found.sum())
    if n_matched < MIN_CORRESPONDENCES:
        return DataTerms(np.zeros((6, 6)), np.zeros(6), n_matched, float("nan"))
    r, jf = world[found] - matched, jac[found].reshape(-1, 6)  # (2n, 6): the two rows of each point
    r2 = np.einsum("ij,ij->i", r, r)
    w = robust_weight(r2, sigma_m)
    wf = np.repeat(w, 2)
    residual = float(np.sqrt(np.sum(w * r2) / np.sum(w))) if np.sum(w) > 0 else float("nan")
    return DataTerms(jf.T @ (wf[:, None] * jf), jf.T @ (wf * r.reshape(-1)), n_matched, residual)


def twist_between(previous_pose: np.ndarray, pose: np.ndarray, turns: float) -> np.ndarray:
    """The constant twist over one turn that carries ``previous_pose`` to ``pose`` in ``turns`` turns."""
    if turns <= 0:
        return np.zeros(3)
    return se2_log(se2_inverse(previous_pose) @ pose) / turns


