"""Frame-to-frame error of a run's odometry against the simulator's truth: the spread of each step's
relative pose (yaw, and translation along and across the ship) around the true step.

It is the error that smears a local map built from a few consecutive frames (the loop closure lays
them on each other by ICP for that reason, docs/intra_scan_motion.md), and whose sum is the drift.

    .venv/bin/python benchmarks/frame_to_frame_error.py RUN_FOLDER [RUN_FOLDER ...] [--bins SECONDS]

``--bins``: also, per run, the mean (bias) and spread of the errors in bins of that many seconds along
the run - where along the route the odometry goes wrong.

RUN_FOLDER: a run folder of `xpress-slam run` or `xpress-slam odometry` on a simulated sequence (it
holds `odometry.tum` and `ground_truth.tum`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from machine import describe_machine
from xpress_slam.geometry import relative_pose, se2, se2_params, wrap_angle
from xpress_slam.io.trajectory_files import read_tum


def steps(path: Path) -> tuple[np.ndarray, np.ndarray]:
    t = read_tum(path)
    poses = np.array([se2(x, y, w) for x, y, w in zip(t.x, t.y, t.yaw)])
    return t.stamps_ns, relative_pose(poses[:-1], poses[1:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--bins", type=float, default=None, help="Seconds per bin of the per-bin table.")
    args = parser.parse_args()
    print(describe_machine())
    print("| run | steps | yaw error std (deg) | along-track std (m) | cross-track std (m) |")
    print("|---|---:|---:|---:|---:|")
    for run in args.runs:
        t_est, est = steps(run / "odometry.tum")
        t_true, true = steps(run / "ground_truth.tum")
        if not np.array_equal(t_est, t_true):
            raise SystemExit(f"{run}: odometry.tum and ground_truth.tum have different stamps")
        e = se2_params(relative_pose(true, est)).reshape(-1, 3)
        print(f"| {run} | {len(e)} | {np.rad2deg(np.std(wrap_angle(e[:, 2]))):.3f} | {np.std(e[:, 0]):.2f} | "
              f"{np.std(e[:, 1]):.2f} |")
        if args.bins:
            print_bins(run, (t_est - t_est[0]) * 1e-9, e, args.bins)


def print_bins(run: Path, t_s: np.ndarray, e: np.ndarray, bin_s: float) -> None:
    """Per bin of ``bin_s`` seconds (by the step's end): along-track mean / std, yaw mean / std."""
    print(f"\n{run}\n| from (s) | steps | along-track mean / std (m) | yaw mean / std (deg) |")
    print("|---:|---:|---:|---:|")
    yaw = np.rad2deg(wrap_angle(e[:, 2]))
    for start in np.arange(0.0, t_s[-1] + 1e-9, bin_s):
        m = (t_s[1:] >= start) & (t_s[1:] < start + bin_s)
        if m.any():
            print(f"| {start:.0f} | {m.sum()} | {e[m, 0].mean():+.2f} / {e[m, 0].std():.2f} | "
                  f"{yaw[m].mean():+.2f} / {yaw[m].std():.2f} |")


if __name__ == "__main__":
    main()
