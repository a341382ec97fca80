"""Place-recognition plots: PR and ROC curves of all methods, and the paper's Fig. 4-like XPRESS view.

Built with ``matplotlib.figure.Figure`` and the Agg canvas (no pyplot state, headless).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse

from ..evaluation.place_recognition import PrCurves, PrMetrics
from ..io.tables import fmt
from ..place_recognition.xpress import XpressDescriptor
from .figure import save_figure


def plot_pr_curves(path: str | Path, curves: dict[str, PrCurves], metrics: dict[str, PrMetrics],
                   title: str = "") -> Path:
    """Precision against recall, every method on one plot (legend: PR-AUC, max F1)."""
    fig = Figure(figsize=(6.0, 5.0))
    ax = fig.add_subplot(1, 1, 1)
    for name, c in curves.items():
        m = metrics[name]
        ax.plot(c.recall, c.precision, lw=1.6, label=f"{name} (AUC {fmt(m.pr_auc)}, F1 {fmt(m.max_f1)})")
    ax.set(xlabel="recall", ylabel="precision", xlim=(0, 1.02), ylim=(0, 1.02), title=title or "precision-recall")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    return save_figure(fig, path)


def plot_roc_curves(path: str | Path, curves: dict[str, PrCurves], metrics: dict[str, PrMetrics],
                    title: str = "") -> Path:
    """True positive rate against false alarm rate, every method on one plot (legend: ROC-AUC)."""
    fig = Figure(figsize=(6.0, 5.0))
    ax = fig.add_subplot(1, 1, 1)
    for name, c in curves.items():
        ax.plot(c.fpr, c.recall, lw=1.6, label=f"{name} (ROC {fmt(metrics[name].roc_auc)})")
    ax.plot([0, 1], [0, 1], color="0.6", lw=0.8, ls="--")
    ax.set(xlabel="false alarm rate", ylabel="true positive rate", xlim=(0, 1.02), ylim=(0, 1.02),
           title=title or "ROC")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    return save_figure(fig, path)


def plot_xpress_frame(path: str | Path, image: np.ndarray, descriptor: XpressDescriptor,
                      cluster_counts: np.ndarray | None = None, frame_index: int | None = None,
                      title: str = "") -> Path:
    """Like the paper's Fig. 4: the ellipses over the radar frame, the cluster count over time, V_ESS."""
    fig = Figure(figsize=(13.0, 4.6))
    ax0 = fig.add_subplot(1, 3, 1)
    ax0.imshow(image, cmap="gray", interpolation="nearest")
    for xc, yc, a, b, theta in descriptor.ellipses:
        ax0.add_patch(Ellipse((xc, yc), 2 * a, 2 * b, angle=np.degrees(theta), fill=False, ec="red", lw=0.8))
    ax0.set_title(f"{descriptor.cluster_count} clusters" + (f" (frame {frame_index})" if frame_index is not None else ""))
    ax0.set_xticks([])
    ax0.set_yticks([])
    ax1 = fig.add_subplot(1, 3, 2)
    if cluster_counts is not None and len(cluster_counts):
        idx = np.flatnonzero(np.asarray(cluster_counts) >= 0)
        ax1.plot(idx, np.asarray(cluster_counts)[idx], lw=1.0)
        if frame_index is not None:
            ax1.axvline(frame_index, color="red", lw=1.0)
    ax1.set(xlabel="frame", ylabel="cluster count $l_F$", title="cluster count over time")
    ax1.grid(alpha=0.3)
    ax2 = fig.add_subplot(1, 3, 3)
    h = descriptor.histogram
    ax2.bar(np.arange(len(h)), h, width=1.0)
    ax2.set(xlabel="range bin", ylabel="sum over azimuth", title=f"$V_{{ESS}}$ (N = {len(h)})")
    ax2.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)
