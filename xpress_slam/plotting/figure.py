"""What the figures share: a ``matplotlib.figure.Figure`` on the Agg canvas (no pyplot state, no
window, so plotting works headless and from threads), the map axes and saving."""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def new_figure(width_in: float, height_in: float):
    """A figure of that size with one axes: ``(fig, ax)``."""
    fig = Figure(figsize=(width_in, height_in))
    return fig, fig.add_subplot(1, 1, 1)


def map_axes(ax, title: str = "", x_label: str = "east [m]", y_label: str = "north [m]", **legend) -> None:
    """Axes of a map: metres, one scale on both axes, a light grid, the legend (``legend``: its options)."""
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.grid(True, alpha=0.3)
    ax.legend(**{"loc": "best", "fontsize": 8, **legend})
    if title:
        ax.set_title(title)


def save_figure(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Write the figure (PNG by the path's suffix), tight around its contents; returns the path."""
    path = Path(path)
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    return path
