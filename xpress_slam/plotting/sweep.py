"""The sweep plot: per setting, the loop-closed ATE of every sequence and their mean, and the loops."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from .figure import save_figure


def plot_sweep(path: str | Path, settings: list[str], sequences: list[str], rows: list[dict[str, Any]],
               title: str = "") -> Path:
    """Two panels over the settings: loop-closed ATE (a dot per sequence, a bar for the mean) and
    accepted / wrong loops summed over the sequences. ``rows``: one per (setting, sequence)."""
    fig = Figure(figsize=(max(6.0, 0.9 * len(settings) + 2.0), 7.0))
    ax_ate, ax_loops = fig.subplots(2, 1, sharex=True)
    x = np.arange(len(settings))
    ok = [r for r in rows if r.get("status") == "ok"]

    def values(label: str, key: str) -> list[float]:
        return [float(r[key]) for r in ok if r.get("setting") == label and isinstance(r.get(key), (int, float))
                and np.isfinite(float(r[key]))]

    means = [np.mean(v) if (v := values(s, "ate_loop_closed_m")) else np.nan for s in settings]
    ax_ate.bar(x, means, color="0.8", label="mean")
    for k, seq in enumerate(sequences):
        ys = [next((float(r["ate_loop_closed_m"]) for r in ok if r.get("setting") == s and r["sequence"] == seq
                    and isinstance(r.get("ate_loop_closed_m"), (int, float))), np.nan) for s in settings]
        ax_ate.plot(x + (k - (len(sequences) - 1) / 2) * 0.08, ys, "o", ms=5, label=seq)
    ax_ate.set_ylabel("loop-closed ATE RMSE (m)")
    ax_ate.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax_ate.grid(axis="y", alpha=0.3)
    width = 0.4
    for k, (key, name) in enumerate((("loops_accepted", "accepted"), ("wrong_loops", "wrong"))):
        ax_loops.bar(x + (k - 0.5) * width, [sum(values(s, key)) for s in settings], width, label=name)
    ax_loops.set_ylabel("loops (all sequences)")
    ax_loops.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax_loops.set_ylim(bottom=0)
    ax_loops.grid(axis="y", alpha=0.3)
    ax_loops.set_xticks(x)
    ax_loops.set_xticklabels(settings, rotation=30, ha="right", fontsize=7)
    if title:
        ax_ate.set_title(title)
    return save_figure(fig, path)
