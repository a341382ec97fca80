"""SLAM plots: trajectories with the accepted loop edges, and the loop candidates coloured by decision
(accepted, wrong against ground truth, rejected by each gate).

Inputs are plain data (trajectories, index pairs), so the notebook and the run-folder writer draw
the same figures. Figures use the Agg canvas (no pyplot state, no window).
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np
from matplotlib.collections import LineCollection

from ..types import Trajectory
from .figure import map_axes, new_figure, save_figure
from .palette import DECISION_COLORS, GATE_COLORS, TRACK_COLORS
from .trajectory import draw_tracks, loop_segments

__all__ = ["DECISION_COLORS", "GATE_COLORS", "draw_loop_candidates", "plot_loop_candidates", "plot_slam_trajectories"]


def plot_slam_trajectories(path: str | Path, reference: Trajectory | None, odometry: Trajectory,
                           optimized: Trajectory, loop_edges: Iterable[tuple[int, int]], title: str = "") -> Path:
    """GPS, odometry-only and loop-closed trajectories (already in the reference frame) with loop edges.

    ``loop_edges`` index into ``optimized``.
    """
    fig, ax = new_figure(7.5, 7.0)
    draw_tracks(ax, {"odometry": odometry, "loop-closed": optimized}, [reference],
                loop_segments(optimized, loop_edges))
    if title:
        ax.set_title(title)
    return save_figure(fig, path)


def decision_color(decision: str) -> str:
    """Colour of a decision: 'accepted', 'wrong' or 'rejected: <gate>'."""
    if decision.startswith("rejected"):
        return GATE_COLORS.get(decision.partition(": ")[2], DECISION_COLORS["rejected"])
    return DECISION_COLORS.get(decision, DECISION_COLORS["rejected"])


def draw_loop_candidates(ax, positions: Trajectory, pairs: np.ndarray, decisions: list[str],
                         background: Trajectory | None = None) -> None:
    """Each candidate as a segment between its two frames' positions, coloured by decision
    ('accepted', 'wrong' = accepted but its pose is wrong against ground truth, 'rejected: <gate>')."""
    bg = background if background is not None else positions
    ax.plot(bg.x, bg.y, "-", color=TRACK_COLORS["gps"], lw=1.0, alpha=0.6, label="trajectory")
    pairs = np.asarray(pairs, int).reshape(-1, 2)
    kinds = sorted(set(decisions), key=lambda d: (d == "wrong", d == "accepted", d))  # rejected drawn first
    for decision in kinds:
        sel = [k for k, d in enumerate(decisions) if d == decision]
        segs = [[(positions.x[i], positions.y[i]), (positions.x[j], positions.y[j])] for i, j in pairs[sel]]
        strong = not decision.startswith("rejected")
        color = decision_color(decision)
        ax.add_collection(LineCollection(segs, colors=color, linewidths=1.8 if strong else 0.8,
                                         alpha=0.9 if strong else 0.6))
        q = pairs[sel, 0]
        ax.plot(positions.x[q], positions.y[q], ".", color=color, ms=5, label=f"{decision} ({len(sel)})")
    map_axes(ax)


def plot_loop_candidates(path: str | Path, positions: Trajectory, pairs: np.ndarray, decisions: list[str],
                         background: Trajectory | None = None, title: str = "") -> Path:
    """The loop-candidate map (see ``draw_loop_candidates``)."""
    fig, ax = new_figure(7.5, 7.0)
    draw_loop_candidates(ax, positions, pairs, decisions, background)
    if title:
        ax.set_title(title)
    return save_figure(fig, path)
