"""The radar map image: registered keyframe points in metres with the loop-closed track over it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..types import Trajectory
from .figure import map_axes, new_figure, save_figure
from .palette import MAP_POINT_COLOR, TRACK_COLORS, color_of


def plot_map(path: str | Path, points_xy: np.ndarray, tracks: dict[str, Trajectory], title: str = "",
             frame_label: str = "east") -> Path:
    """Map points (N, 2) as small dots, ``tracks`` (same frame) over them; axes in metres."""
    fig, ax = new_figure(8.0, 8.0)
    pts = np.asarray(points_xy, float).reshape(-1, 2)
    if len(pts):
        ax.scatter(pts[:, 0], pts[:, 1], s=1.2, c=MAP_POINT_COLOR, marker=".", linewidths=0,
                   label=f"radar map ({len(pts):,} points)", rasterized=True)
    for name, traj in tracks.items():
        if len(traj):
            ax.plot(traj.x, traj.y, "-", lw=1.4, label=name, color=color_of(name) or TRACK_COLORS["loop-closed"],
                    zorder=3)
    north = "north" if frame_label == "east" else "y"
    map_axes(ax, title, f"{frame_label} [m]", f"{north} [m]", markerscale=20)
    return save_figure(fig, path)
