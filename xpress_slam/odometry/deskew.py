"""Motion compensation of a radar turn ("deskewing") under a constant-velocity model. Pure functions.

An antenna turn takes seconds (2.5 s at 24 rpm), during which the ship moves 15-20 m and may turn
several degrees, so each spoke of an image is seen from another pose. A point detected in the spoke
swept ``s`` turns after the frame's stamp (``RadarSettings.spoke_time_turns``) was seen from the pose
``exp(s xi)`` relative to the stamp's pose, where ``xi`` is the ship's twist over one turn; moving it
by that pose puts every point in the vessel frame at the stamp.

This is KISS-ICP's model (``Preprocessor``: ``exp((t - 1) omega) @ p`` per point) applied directly in
SE(2): KISS-ICP's own implementation normalises the per-point times to the scan's first and last
point and takes the last point as the reference, whereas here the reference is the stamp (start,
middle or end of the turn) and a turn whose first or last spokes see nothing must not stretch the
others' times.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from ..types import RadarSettings

SMALL_ANGLE = 1e-9


def se2_log(m: np.ndarray) -> np.ndarray:
    """The twist (vx, vy, omega) whose exponential is the SE(2) matrix ``m``."""
    theta = float(np.arctan2(m[1, 0], m[0, 0]))
    t = np.asarray(m[:2, 2], float)
    if abs(theta) < SMALL_ANGLE:
        return np.array([t[0], t[1], theta])
    a, b = np.sin(theta) / theta, (1.0 - np.cos(theta)) / theta
    v_inv = np.array([[a, b], [-b, a]]) / (a * a + b * b)
    v = v_inv @ t
    return np.array([v[0], v[1], theta])


def se2_exp_many(twists: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exponentials of (N, 3) twists: (cos theta, sin theta, (N, 2) translations)."""
    vx, vy, theta = twists[:, 0], twists[:, 1], twists[:, 2]
    small = np.abs(theta) < SMALL_ANGLE
    safe = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta ** 2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, theta / 2.0, (1.0 - np.cos(safe)) / safe)
    t = np.stack([a * vx - b * vy, b * vx + a * vy], axis=-1)
    return np.cos(theta), np.sin(theta), t


def deskew_points(points: np.ndarray, time_turns: np.ndarray, motion_per_turn: np.ndarray) -> np.ndarray:
    """(N, 2) vessel-frame points seen ``time_turns`` turns after the stamp -> the vessel frame at the stamp.

    ``motion_per_turn`` is the SE(2) matrix of the ship's motion over one turn (the pose one turn after
    the stamp in the stamp's frame), assumed constant over the turn.
    """
    points = np.asarray(points, float)
    if len(points) == 0:
        return points.reshape(0, 2)
    xi = se2_log(np.asarray(motion_per_turn, float))
    c, s, t = se2_exp_many(np.asarray(time_turns, float)[:, None] * xi[None, :])
    x, y = points[:, 0], points[:, 1]
    return np.stack([c * x - s * y + t[:, 0], s * x + c * y + t[:, 1]], axis=-1)


def se2_exp(twist: np.ndarray) -> np.ndarray:
    """The 3x3 SE(2) matrix of one twist (vx, vy, omega)."""
    c, s, t = se2_exp_many(np.asarray(twist, float)[None, :])
    return np.array([[c[0], -s[0], t[0, 0]], [s[0], c[0], t[0, 1]], [0.0, 0.0, 1.0]])


def motion_per_turn(delta: np.ndarray, dt_s: float, period_s: float) -> np.ndarray:
    """The SE(2) motion over one antenna turn from a motion ``delta`` over ``dt_s`` seconds (constant twist)."""
    if dt_s <= 0:
        return np.eye(3)
    return se2_exp(se2_log(np.asarray(delta, float)) * (period_s / dt_s))


@lru_cache(maxsize=8)
def _image_grid(size_px: int, resolution_m: float,
                settings: RadarSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vessel-frame metres (x, y) of every pixel and when (turns after the stamp) its bearing is swept."""
    c = (size_px - 1) / 2.0
    idx = np.arange(size_px, dtype=np.float32)
    x = np.repeat(((c - idx) * resolution_m)[:, None], size_px, axis=1)
    y = np.repeat(((c - idx) * resolution_m)[None, :], size_px, axis=0)
    time_turns = settings.spoke_time_turns(np.arctan2(-y, x)).astype(np.float32)
    for a in (x, y, time_turns):
        a.setflags(write=False)
    return x, y, time_turns


def deskew_image(image: np.ndarray, settings: RadarSettings, motion_per_turn: np.ndarray) -> np.ndarray:
    """A heading-up Cartesian radar image resampled so that every pixel shows what lay there in the vessel
    frame at the stamp (each spoke moved by the pose it was swept from, as ``deskew_points`` moves points).

    ``image`` may be a downsampled frame: its resolution follows from ``settings`` and its size.
    """
    size = image.shape[0]
    res = settings.resolution_m * settings.image_size_px / size
    x, y, time_turns = _image_grid(size, float(res), settings)
    vx, vy, w = (np.float32(v) for v in se2_log(np.asarray(motion_per_turn, float)))
    # the exponential of s xi to third order in theta = s omega (a spoke turns by less than 0.1 rad: the
    # error is below a millimetre at the image edge), polynomials being cheaper than sin and cos per pixel
    theta = time_turns * w
    theta2 = theta * theta
    a = 1.0 - theta2 / np.float32(6.0)  # sin(theta) / theta
    b = theta * (0.5 - theta2 / np.float32(24.0))  # (1 - cos(theta)) / theta
    dx = x - time_turns * (a * vx - b * vy)  # q - t(s): the pixel relative to the spoke's origin ...
    dy = y - time_turns * (b * vx + a * vy)
    c, s = 1.0 - theta2 * np.float32(0.5), theta * a
    centre = np.float32((size - 1) / 2.0)
    map_rows = centre - (c * dx + s * dy) / np.float32(res)  # ... turned back by the spoke's yaw: R(-theta)
    map_cols = centre - (c * dy - s * dx) / np.float32(res)
    return cv2.remap(image, map_cols, map_rows, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
