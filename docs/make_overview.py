"""Draw docs/overview.png, the README's picture, from a SLAM run folder and its sequence.

    xpress-slam simulate complex_island --out data/complex_island
    xpress-slam run data/complex_island --out results
    .venv/bin/python docs/make_overview.py data/complex_island results/complex_island/run/latest

Left: one radar frame as the readers give it (heading-up, bow at the top); right: the loop-closed
radar map (map.ply) with the GPS, odometry-only and loop-closed tracks (the run's *_enu.tum files).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from matplotlib.figure import Figure

from xpress_slam.datasets import open_sequence
from xpress_slam.io.map_files import read_ply
from xpress_slam.io.trajectory_files import read_tum
from xpress_slam.plotting.palette import MAP_POINT_COLOR, TRACK_COLORS
from xpress_slam.plotting.figure import save_figure


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sequence", type=Path)
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--frame", type=int, default=100)
    ap.add_argument("--out", type=Path, default=Path(__file__).with_name("overview.png"))
    args = ap.parse_args()

    seq = open_sequence(args.sequence)
    frame = seq[args.frame]
    points = read_ply(args.run_dir / "map.ply")
    fig = Figure(figsize=(11.0, 5.2))
    ax0, ax1 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    half = frame.image.shape[0] / 2 * frame.resolution_m
    ax0.imshow(frame.image, cmap="gray", extent=(-half, half, -half, half))
    ax0.set_title(f"radar frame {args.frame}: heading-up, bow at the top")
    ax0.set_xlabel("starboard [m]")
    ax0.set_ylabel("ahead [m]")
    ax1.scatter(points[:, 0], points[:, 1], s=0.15, c=MAP_POINT_COLOR, marker=".", linewidths=0, rasterized=True,
                label="radar map")
    for name, stem, lw in (("GPS", "gps_reference_enu", 3.0), ("odometry", "odometry_enu", 1.4),
                           ("loop-closed", "optimized_enu", 1.4)):
        t = read_tum(args.run_dir / f"{stem}.tum")
        ax1.plot(t.x, t.y, "-", lw=lw, color=TRACK_COLORS[name.lower()], alpha=0.6 if name == "GPS" else 1.0,
                 label=name, zorder=3)
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.set_xlabel("east [m]")
    ax1.set_ylabel("north [m]")
    ax1.set_title(f"{seq.name}: loop-closed map and tracks")
    ax1.legend(loc="lower left", fontsize=8, markerscale=15)
    fig.tight_layout()
    print(save_figure(fig, args.out, dpi=72))


if __name__ == "__main__":
    main()
