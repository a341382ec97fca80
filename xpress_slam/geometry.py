"""The one set of SE(2) helpers used everywhere.

Poses are planar: (x, y, yaw) with yaw in radians, counter-clockwise from the x axis. In the world
frame x points east and y north (local ENU); in the vessel frame x points to the bow and y to port.
Matrices are 3x3 homogeneous SE(2) or 4x4 SE(3) with z = 0.
"""

from __future__ import annotations

import numpy as np


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def se2(x: float | np.ndarray, y: float | np.ndarray, yaw: float | np.ndarray) -> np.ndarray:
    """SE(2) matrix (3x3) or a stack of them (N, 3, 3) from x, y, yaw."""
    x, y, yaw = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(yaw, float))
    c, s = np.cos(yaw), np.sin(yaw)
    m = np.zeros(x.shape + (3, 3))
    m[..., 0, 0], m[..., 0, 1], m[..., 0, 2] = c, -s, x
    m[..., 1, 0], m[..., 1, 1], m[..., 1, 2] = s, c, y
    m[..., 2, 2] = 1.0
    return m


def se2_params(m: np.ndarray) -> np.ndarray:
    """(x, y, yaw) from an SE(2) (3x3) or SE(3) (4x4) matrix, or a stack of them -> (..., 3)."""
    m = np.asarray(m, float)
    if m.shape[-2:] == (4, 4):
        return np.stack([m[..., 0, 3], m[..., 1, 3], np.arctan2(m[..., 1, 0], m[..., 0, 0])], axis=-1)
    return np.stack([m[..., 0, 2], m[..., 1, 2], np.arctan2(m[..., 1, 0], m[..., 0, 0])], axis=-1)


def se2_inverse(m: np.ndarray) -> np.ndarray:
    """Inverse of an SE(2) matrix or a stack of them."""
    m = np.asarray(m, float)
    out = np.zeros_like(m)
    rt = np.swapaxes(m[..., :2, :2], -1, -2)
    out[..., :2, :2] = rt
    out[..., :2, 2] = -np.einsum("...ij,...j->...i", rt, m[..., :2, 2])
    out[..., 2, 2] = 1.0
    return out


def relative_pose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The pose of b seen from a: inv(a) @ b, for single matrices or stacks."""
    return se2_inverse(a) @ np.asarray(b, float)


def pose_distance(a: np.ndarray, b: np.ndarray, lever_m: float) -> float:
    """How far apart two SE(2) poses put things at ``lever_m``: the translation between them plus
    the yaw between them times the lever (a yaw error moves a point ``lever_m`` away by about that)."""
    e = se2_params(relative_pose(a, b))
    return float(np.hypot(e[0], e[1]) + abs(wrap_angle(e[2])) * lever_m)


def se2_to_se3(m: np.ndarray) -> np.ndarray:
    """Embed SE(2) matrices in SE(3) with z = 0: (..., 3, 3) -> (..., 4, 4)."""
    m = np.asarray(m, float)
    out = np.zeros(m.shape[:-2] + (4, 4))
    out[..., :2, :2] = m[..., :2, :2]
    out[..., :2, 3] = m[..., :2, 2]
    out[..., 2, 2] = 1.0
    out[..., 3, 3] = 1.0
    return out


def se3_to_se2(m: np.ndarray) -> np.ndarray:
    """Project SE(3) matrices to the plane (drops z, roll and pitch): (..., 4, 4) -> (..., 3, 3)."""
    p = se2_params(m)
    return se2(p[..., 0], p[..., 1], p[..., 2])


def yaw_to_quaternion(yaw: np.ndarray) -> np.ndarray:
    """Unit quaternions (qx, qy, qz, qw) of rotations about z by yaw -> (..., 4)."""
    yaw = np.asarray(yaw, float)
    zeros = np.zeros_like(yaw)
    return np.stack([zeros, zeros, np.sin(yaw / 2.0), np.cos(yaw / 2.0)], axis=-1)


def quaternion_to_yaw(q: np.ndarray) -> np.ndarray:
    """Yaw of quaternions (qx, qy, qz, qw) (..., 4), the heading of their rotated x axis."""
    q = np.asarray(q, float)
    qx, qy, qz, qw = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def transform_points(m: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply one SE(2) matrix to (N, 2) points."""
    points = np.asarray(points, float)
    return points @ m[:2, :2].T + m[:2, 2]


def points_to_3d(points: np.ndarray) -> np.ndarray:
    """(N, 2) points as (N, 3) with z = 0 (what KISS-ICP's voxel maps take)."""
    p = np.asarray(points, float).reshape(-1, 2)
    return np.column_stack([p, np.zeros(len(p))])


def compass_to_yaw(heading_rad: np.ndarray | float) -> np.ndarray | float:
    """Compass heading (clockwise from north) to ENU yaw (counter-clockwise from east)."""
    return wrap_angle(np.pi / 2.0 - np.asarray(heading_rad))


def yaw_to_compass(yaw: np.ndarray | float) -> np.ndarray | float:
    """ENU yaw to compass heading in [0, 2 pi)."""
    return (np.pi / 2.0 - np.asarray(yaw)) % (2.0 * np.pi)


def fit_rigid_2d(source_xy: np.ndarray, target_xy: np.ndarray,
                 allow_reflection: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares R (2x2), t with target ~ R @ source + t, no scale (Kabsch / Umeyama 1991).

    R is a proper rotation unless ``allow_reflection`` (then a mirror is returned when it fits better).
    """
    p, q = np.asarray(source_xy, float), np.asarray(target_xy, float)
    mp, mq = p.mean(axis=0), q.mean(axis=0)
    u, _, vt = np.linalg.svd((q - mq).T @ (p - mp))
    d = np.eye(2)
    if not allow_reflection and np.linalg.det(u) * np.linalg.det(vt) < 0:
        d[1, 1] = -1.0
    r = u @ d @ vt
    return r, mq - r @ mp
