"""Multi-session plots: every session on one map with the inter-session loops, and the
relocalisation error over time. Agg canvas only."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..types import Trajectory
from .figure import new_figure, save_figure
from .palette import LOOP_EDGE_COLOR, TRACK_COLORS
from .trajectory import draw_tracks


def plot_sessions(path: str | Path, sessions: dict[str, Trajectory], loop_segments: np.ndarray,
                  references: dict[str, Trajectory] | None = None, title: str = "") -> Path:
    """Each session's trajectory (one colour per session) and the inter-session loops as segments
    between the two keyframes' positions; ``loop_segments``: (n, 2, 2) end points. GPS underneath."""
    fig, ax = new_figure(8.0, 7.5)
    draw_tracks(ax, sessions, (references or {}).values(), loop_segments, loop_label="inter-session loops")
    if title:
        ax.set_title(title)
    return save_figure(fig, path)


def plot_localization_error(path: str | Path, time_s: np.ndarray, error_m: np.ndarray, fixes_s: np.ndarray,
                            title: str = "") -> Path:
    """Position error against GPS over time from the first fix, the (re-)anchoring moments marked."""
    fig, ax = new_figure(8.0, 3.5)
    ax.plot(time_s, error_m, "-", color=TRACK_COLORS["loop-closed"], lw=1.2, label="position error")
    for k, t in enumerate(np.asarray(fixes_s, float)):
        ax.axvline(t, color=LOOP_EDGE_COLOR, lw=0.8, alpha=0.6, label="fix" if k == 0 else None)
    ax.set_xlabel("time since the session's start [s]")
    ax.set_ylabel("error [m]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title)
    return save_figure(fig, path)
