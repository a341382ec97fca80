"""Trajectory plots: the one map of tracks (references, estimates, loop edges) that every trajectory
figure draws, and position error over travelled distance."""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np
from matplotlib.collections import LineCollection

from ..types import Trajectory
from .figure import map_axes, new_figure, save_figure
from .palette import LOOP_EDGE_COLOR, TRACK_COLORS, color_of


def loop_segments(track: Trajectory, pairs: Iterable[tuple[int, int]]) -> np.ndarray:
    """(n, 2, 2) end points of loop edges (frame index pairs) on ``track``; pairs off its end are left out."""
    segs = [[(track.x[i], track.y[i]), (track.x[j], track.y[j])] for i, j in pairs
            if i < len(track) and j < len(track)]
    return np.asarray(segs, float).reshape(-1, 2, 2)


def draw_tracks(ax, tracks: dict[str, Trajectory], references: Iterable[Trajectory | None] = (),
                loop_segments: np.ndarray | None = None, loop_label: str = "loop edges",
                reference_label: str = "GPS") -> None:
    """Trajectories on ``ax`` in east-north metres: the references (GPS) wide and pale underneath,
    labelled once; each track in its palette colour (else the next of the cycle) with its start
    marked; loop edges as segments, ``loop_segments`` (n, 2, 2), with both ends marked (close
    revisits make short edges)."""
    ref_color = color_of(reference_label) or TRACK_COLORS["gps"]
    shown = [r for r in references if r is not None and len(r)]
    for k, ref in enumerate(shown):
        ax.plot(ref.x, ref.y, "-", color=ref_color, lw=2.6, alpha=0.45, label=reference_label if k == 0 else None)
        ax.plot(ref.x[0], ref.y[0], "o", color=ref_color, ms=6)
    for name, t in tracks.items():
        if len(t):
            line, = ax.plot(t.x, t.y, "-", lw=1.3, label=name, color=color_of(name))
            ax.plot(t.x[0], t.y[0], "o", ms=4, color=line.get_color())
    seg = np.zeros((0, 2, 2)) if loop_segments is None else np.asarray(loop_segments, float).reshape(-1, 2, 2)
    if len(seg):
        ax.add_collection(LineCollection(seg, colors=LOOP_EDGE_COLOR, linewidths=1.0, alpha=0.8))
        ends = seg.reshape(-1, 2)
        ax.plot(ends[:, 0], ends[:, 1], "o", ms=4, mfc="none", color=LOOP_EDGE_COLOR,
                label=f"{loop_label} ({len(seg)})")
    map_axes(ax)


def plot_trajectories(path: str | Path, reference: Trajectory | None, estimates: dict[str, Trajectory],
                      title: str = "", reference_label: str = "GPS") -> Path:
    """Estimates (already in the reference's frame) over the reference, east-north in metres."""
    fig, ax = new_figure(7.5, 7.0)
    draw_tracks(ax, estimates, [reference], reference_label=reference_label)
    if title:
        ax.set_title(title)
    return save_figure(fig, path)


def plot_error_over_distance(path: str | Path, series: dict[str, tuple[np.ndarray, np.ndarray]],
                             title: str = "") -> Path:
    """Position error after alignment against distance travelled: ``{name: (distance_m, error_m)}``."""
    fig, ax = new_figure(8.0, 4.0)
    for name, (dist, err) in series.items():
        d, e = np.asarray(dist, float) / 1000.0, np.asarray(err, float)
        if len(e):
            ax.plot(d, e, lw=1.2, label=f"{name} (RMSE {np.sqrt(np.mean(e ** 2)):.1f} m)", color=color_of(name))
    ax.set_xlabel("distance travelled [km]")
    ax.set_ylabel("position error [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    if title:
        ax.set_title(title)
    return save_figure(fig, path)
