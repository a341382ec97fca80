"""TUM and KITTI trajectory files, as evo and most SLAM tools read them.

* TUM: ``t x y z qx qy qz qw`` per line, space separated, t in seconds.
* KITTI: the 12 values of the 3x4 pose matrix per line, plus a side file of timestamps (seconds).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..datasets.base import parse_rows, to_float
from ..errors import DataError
from ..geometry import quaternion_to_yaw, yaw_to_quaternion
from ..types import Trajectory


def write_tum(path: str | Path, traj: Trajectory) -> Path:
    path = Path(path)
    q = yaw_to_quaternion(traj.yaw)
    t = traj.stamps_ns.astype(np.float64) * 1e-9
    with path.open("w") as fh:
        for i in range(len(traj)):
            fh.write(f"{t[i]:.9f} {traj.x[i]:.6f} {traj.y[i]:.6f} 0.000000 "
                     f"{q[i, 0]:.9f} {q[i, 1]:.9f} {q[i, 2]:.9f} {q[i, 3]:.9f}\n")
    return path


def read_tum(path: str | Path) -> Trajectory:
    """Read a TUM file; z, roll and pitch are dropped (planar)."""
    path = Path(path)
    rows = parse_rows(path, 8, delimiter=None, allow_header=False)
    if not rows:
        raise DataError("no poses in TUM file", path)
    vals = np.array([[to_float(v, path, line, "value") for v in f] for line, f in rows])
    q = vals[:, 4:8]
    norms = np.linalg.norm(q, axis=1)
    if np.any(np.abs(norms - 1.0) > 1e-3):
        bad = int(np.argmax(np.abs(norms - 1.0) > 1e-3))
        raise DataError("quaternion is not unit length", path, rows[bad][0])
    stamps = np.round(vals[:, 0] * 1e9).astype(np.int64)
    if np.any(np.diff(stamps) <= 0):
        bad = int(np.argmax(np.diff(stamps) <= 0)) + 1
        raise DataError("timestamps are not strictly increasing", path, rows[bad][0])
    return Trajectory(stamps, vals[:, 1], vals[:, 2], quaternion_to_yaw(q))


def write_kitti(path: str | Path, traj: Trajectory, timestamps_path: str | Path | None = None) -> Path:
    """KITTI poses; the timestamps go to ``<stem>_times.txt`` unless a path is given."""
    path = Path(path)
    poses = traj.se3()[:, :3, :].reshape(-1, 12)
    np.savetxt(path, poses, fmt="%.9e")
    tpath = Path(timestamps_path) if timestamps_path else path.with_name(path.stem + "_times.txt")
    np.savetxt(tpath, traj.stamps_ns.astype(np.float64) * 1e-9, fmt="%.9f")
    return path
