"""Preview of a simulated sequence: the world map with the route beside a few radar frames.

A person should see at a glance that the frames look like a ship's X-band radar: islands as bright
faces with shadows behind them, anchored vessels as blobs, sea clutter near the centre, nothing in
the blind zone.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence as Seq

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from ..io.tables import counted
from ..simulation.simulator import SimulatedSequence
from .figure import save_figure
from .palette import TRACK_COLORS


def _frame_picks(n: int, k: int) -> list[int]:
    return sorted({int(round(v)) for v in np.linspace(0, n - 1, k + 2)[1:-1]}) if n > k else list(range(n))


def _plot_weather(ax, sim: SimulatedSequence) -> None:
    """Rain cells of ``simulation.weather``: their track while it rains, the 1-sigma disc at mid-life."""
    weather = getattr(sim, "weather", None)
    if weather is None or not weather.cfg.rain:
        return
    t = np.linspace(0.0, sim.duration_s, 200)
    states = [weather.at(float(v)) for v in t]
    for k, spec in enumerate(weather.cfg.rain):
        wet = np.array([s.rain_rate_mmph[k] > 0 for s in states])
        if not wet.any():
            continue
        track = np.array([s.rain_center_m[k] for s in states])[wet]
        mid = track[len(track) // 2]
        ring = np.linspace(0, 2 * np.pi, 60)
        disc = np.stack([mid[0] + spec.radius_m * np.cos(ring), mid[1] + spec.radius_m * np.sin(ring)], 1)
        ax.add_patch(Polygon(disc,
                             closed=True, facecolor="tab:cyan", alpha=0.25, edgecolor="tab:blue", lw=0.8,
                             label="rain cell (mid-life, 1 sigma)" if k == 0 else None))
        ax.plot(track[:, 0], track[:, 1], ":", color="tab:blue", lw=1.0)
        first, last = t[wet][0], t[wet][-1]
        ax.annotate(f"{spec.rain_rate_mmph:g} mm/h, {first:.0f}-{last:.0f} s", mid, fontsize=7, color="tab:blue")


def _weather_line(sim: SimulatedSequence) -> str:
    weather = getattr(sim, "weather", None)
    if weather is None or not weather.has_sea:
        return ""
    steps = ", ".join(f"{s.sea_state:g} from {s.from_s:.0f} s" for s in weather.sea_steps)
    return f"sea state {steps}"


def plot_simulation_preview(path: str | Path, sim: SimulatedSequence, frames: Seq[int] | None = None,
                            dpi: int = 110) -> Path:
    """Write a PNG: world map and route (left), four frames heading-up (right)."""
    frames = list(frames) if frames is not None else _frame_picks(len(sim), 4)
    fig = Figure(figsize=(17, 8.4))
    grid = fig.add_gridspec(2, 3, width_ratios=[2.0, 1.0, 1.0], wspace=0.06, hspace=0.1)
    ax = fig.add_subplot(grid[:, 0])
    gt = sim.ground_truth
    r = sim.settings.max_range_m
    x0, x1 = gt.x.min() - r, gt.x.max() + r
    y0, y1 = gt.y.min() - r, gt.y.max() + r
    for poly in sim.static_world.land:
        face = "0.35" if poly.kind in ("island", "coast", "bank") else "0.1"
        ax.add_patch(Polygon(poly.outline_m, closed=True, facecolor=face, edgecolor="0.2", lw=0.5))
    targets = sim.targets_at(frames[0] if frames else 0)
    kinds = np.array(targets.kind)
    styles = {"anchored": ("tab:orange", 9, "anchored vessels (this session)"), "buoy": ("tab:green", 10, "buoys"),
              "moving": ("tab:purple", 14, "vessels under way"), "moored": ("tab:brown", 6, "moored boats"),
              "post": ("tab:olive", 3, "posts")}
    for kind, (color, size, label) in styles.items():
        sel = kinds == kind
        if sel.any():
            ax.scatter(targets.x_m[sel], targets.y_m[sel], s=size, c=color, label=label, zorder=3)
    for (cx, cy), rad in zip(sim.session.rain.center_m, sim.session.rain.radius_m):
        ax.add_patch(Polygon(np.stack([cx + rad * np.cos(np.linspace(0, 2 * np.pi, 60)),
                                       cy + rad * np.sin(np.linspace(0, 2 * np.pi, 60))], 1), closed=True,
                             facecolor="tab:blue", alpha=0.12, edgecolor="none"))
    _plot_weather(ax, sim)
    ax.plot(gt.x, gt.y, "-", color=TRACK_COLORS["ground truth"], lw=1.2, label="own ship (truth)")
    ax.plot(gt.x[0], gt.y[0], "o", color=TRACK_COLORS["ground truth"], ms=6)
    for k, i in enumerate(frames):
        ax.annotate(str(k + 1), (gt.x[i], gt.y[i]), color="white", fontsize=9, ha="center", va="center",
                    bbox=dict(boxstyle="circle,pad=0.2", fc=TRACK_COLORS["ground truth"], ec="none"), zorder=5)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_facecolor("#dfe9f3")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    st = sim.stats
    weather = _weather_line(sim)
    ax.set_title(f"{sim.name} (seed {sim.seed}): {len(sim)} frames, {st.length_m / 1000:.1f} km, "
                 f"{st.laps:.1f} laps, {counted(st.revisits, 'revisit stretch', 'revisit stretches')}" + (f"\n{weather}" if weather else ""),
                 fontsize=10)
    ax.legend(loc="lower left", fontsize=8, framealpha=0.8)
    spots = [(0, 1), (0, 2), (1, 1), (1, 2)]
    for k, i in enumerate(frames[:4]):
        fa = fig.add_subplot(grid[spots[k]])
        fa.imshow(sim[i].image, cmap="gray", vmin=0, vmax=255, interpolation="antialiased")
        fa.set_title(f"{k + 1}: frame {i} (bow up, starboard right)", fontsize=8)
        fa.set_xticks([])
        fa.set_yticks([])
    return save_figure(fig, path, dpi)
