"""Each point of a radar turn at the pose its spoke was swept from, and what a registration's points say
about the turn. Pure functions.

A turn's spokes are swept over seconds while the ship moves, so a turn has no single pose. A turn is
described by its pose ``T`` at the frame's stamp and its twist ``xi`` (vx, vy, omega) over one turn in
the vessel frame at the stamp: the spoke swept ``s`` turns after the stamp
(``RadarSettings.spoke_time_turns``) was seen from ``T exp(s xi)``, so its point ``p`` lies at
``T exp(s xi) p`` in the world, and at ``exp(s xi) p`` in the vessel frame at the stamp
(``points_at_stamp``). ``data_terms`` gives the matches of a registered turn against the map and the
Gauss-Newton information of (pose, twist) they carry: the turn judge's overlap test and the
registration's uncertainty come from it.

The twist itself comes from the image priors' guess of the motion since the previous turn. Solving it
from the turn's own points together with the pose (a continuous-time refinement, as CT-ICP) was built
and measured: it made the odometry worse (docs/intra_scan_motion.md), so it is not done.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import se2_inverse
from .deskew import se2_exp_many, se2_log

CORRESPONDENCE_SIGMAS = 3.0
"""A map point farther than this many kernel sigmas from a moved point is no correspondence (KISS-ICP)."""

MIN_CORRESPONDENCES = 10

@dataclass
class TurnEstimate:
    """The registration of one turn."""

    pose: np.ndarray
    """3x3 SE(2) world pose at the stamp."""
    twist: np.ndarray
    """(3,) motion over one turn (vx, vy, omega) in the vessel frame at the stamp."""
    points: np.ndarray
    """(N, 2) the turn's points moved to the vessel frame at the stamp by their spoke's pose."""
    n_registered: int
    """Points the registration used (subsampled at the image resolution)."""
    n_matched: int
    """Points with a map point within the correspondence distance at the solution."""
    residual_m: float
    """Robust RMS distance of the matched points to their map points (m)."""
    information: np.ndarray
    """(6, 6) Gauss-Newton information of (pose, twist) from the points alone, in sigma units (the data's
    constraint per direction: a near-zero eigenvalue is a direction the points leave open)."""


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


