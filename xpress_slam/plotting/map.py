"""The radar map image: registered keyframe points in metres with the loop-closed track over it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..types import Trajectory
from .figure import map_axes, new_figure, save_figure
from .palette import MAP_POINT_COLOR, TRACK_COLORS, UNCERTAINTY_COLOR, color_of


ELLIPSES_ALONG_TRACK = 40
"""About this many uncertainty ellipses are drawn along the track (every k-th pose)."""


def plot_map(path: str | Path, points_xy: np.ndarray, tracks: dict[str, Trajectory], title: str = "",
             frame_label: str = "east", covariances: np.ndarray | None = None) -> Path:
    """Map points (N, 2) as small dots, ``tracks`` (same frame) over them; axes in metres. With
    ``covariances`` ((N, 2, 2), the position covariance of each pose of the loop-closed track in the
    map's frame), the 3-sigma ellipses of every k-th pose."""
    fig, ax = new_figure(8.0, 8.0)
    pts = np.asarray(points_xy, float).reshape(-1, 2)
    if len(pts):
        ax.scatter(pts[:, 0], pts[:, 1], s=1.2, c=MAP_POINT_COLOR, marker=".", linewidths=0,
                   label=f"radar map ({len(pts):,} points)", rasterized=True)
    for name, traj in tracks.items():
        if len(traj):
            ax.plot(traj.x, traj.y, "-", lw=1.4, label=name, color=color_of(name) or TRACK_COLORS["loop-closed"],
                    zorder=3)
    if covariances is not None and "loop-closed" in tracks and len(tracks["loop-closed"]):
        _ellipses(ax, tracks["loop-closed"].xy, np.asarray(covariances, float))
    north = "north" if frame_label == "east" else "y"
    map_axes(ax, title, f"{frame_label} [m]", f"{north} [m]", markerscale=20)
    return save_figure(fig, path)


def _ellipses(ax, centres: np.ndarray, covariances: np.ndarray, n_sigma: float = 3.0) -> None:
    """The ``n_sigma`` ellipses of about ``ELLIPSES_ALONG_TRACK`` of the positions, evenly along the track."""
    from matplotlib.patches import Ellipse

    n = min(len(centres), len(covariances))
    step = max(1, n // ELLIPSES_ALONG_TRACK)
    for k, idx in enumerate(range(0, n, step)):
        values, vectors = np.linalg.eigh(covariances[idx])
        width, height = 2.0 * n_sigma * np.sqrt(np.maximum(values[::-1], 0.0))
        angle = float(np.degrees(np.arctan2(vectors[1, 1], vectors[0, 1])))
        ax.add_patch(Ellipse(tuple(centres[idx]), width, height, angle=angle, fill=False, lw=0.9,
                             color=UNCERTAINTY_COLOR, zorder=4,
                             label=f"{n_sigma:g}-sigma ellipses, to scale (one every {step} poses)" if k == 0
                             else None))
