"""``xpress-slam simulate`` and ``xpress-slam scenarios``: the X-band radar simulator."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich import box
from rich.table import Table

from .app import app, console, progress_bar


@app.command("simulate")
def simulate_cmd(
    scenario: str = typer.Argument(..., help="Preset name (see `xpress-slam scenarios`)."),
    out: Path = typer.Option(..., "--out", "-o", help="Sequence folder to write (must be empty or absent)."),
    seed: int = typer.Option(0, "--seed", help="Session seed: anchored vessels, noise, GPS errors."),
    frames: Optional[int] = typer.Option(None, "--frames", "-n", min=1, help="Number of frames (default: preset)."),
    preview: bool = typer.Option(False, "--preview", help="Also write <out>/preview.png (map + frames)."),
    image_size: Optional[int] = typer.Option(None, "--image-size", min=64,
                                             help="Image side in px; the resolution follows to keep the range."),
    config: Optional[Path] = typer.Option(None, "--config", "-c",
                                          help="YAML of simulation fields to change (e.g. clutter: {sea_state: 5})."),
) -> None:
    """Simulate a scenario and write it in the MOANA layout.

    Example: xpress-slam simulate single_island --out data/single_island --preview
    """
    from ..config_base import deep_merge, read_yaml_mapping
    from ..datasets.moana import MoanaWriter
    from ..simulation import get_scenario, simulate, write_sequence

    overrides = read_yaml_mapping(config, expected="a mapping of simulation sections (world, route, sensor, ...)"
                                  ).data if config is not None else {}
    if image_size is not None:
        base = get_scenario(scenario, overrides).sensor
        overrides = deep_merge(overrides, {"sensor": {"image_size_px": image_size,
                                                       "resolution_m": base.resolution_m * base.image_size_px
                                                       / image_size}})
    cfg = get_scenario(scenario, overrides)
    writer = MoanaWriter(out)  # refuses a non-empty folder before any work is done
    sim = simulate(cfg, seed=seed, n_frames=frames)
    with progress_bar(f"simulating {cfg.name}", len(sim)) as advance:
        write_sequence(sim, out, progress=advance, writer=writer)
    st = sim.stats
    table = Table(title=f"{cfg.name} -> {out}")
    for col in ("frames", "image", "route", "laps", "revisits", "anchored", "GPS fixes"):
        table.add_column(col, justify="right")
    table.add_row(str(len(sim)), f"{sim.settings.image_size_px} px @ {sim.settings.resolution_m:g} m",
                  f"{st.length_m / 1000:.2f} km", f"{st.laps:.2f}", str(st.revisits), str(len(sim.session.anchored)),
                  str(len(sim.gps)))
    console.print(table)
    if preview:
        from ..plotting.simulation import plot_simulation_preview

        console.print(f"preview: {plot_simulation_preview(Path(out) / 'preview.png', sim)}")


@app.command("scenarios")
def scenarios_cmd() -> None:
    """List the simulator's presets: frames, route length, laps and revisits (no frames rendered)."""
    from ..simulation import DEFAULT_SCENARIO, SCENARIOS
    from ..simulation.scenarios import scenario_rows

    table = Table(title=f"simulator presets (default: {DEFAULT_SCENARIO})", box=box.SIMPLE_HEAD)
    for col in ("name", "frames", "px", "m/px", "km", "laps", "revisits", "%"):
        table.add_column(col, justify="left" if col == "name" else "right", no_wrap=True)
    rows = scenario_rows(SCENARIOS)
    for row in rows:
        cfg = SCENARIOS[row["name"]].sensor
        table.add_row(row["name"], str(row["frames"]), str(cfg.image_size_px), f"{cfg.resolution_m:g}",
                      f"{row['route_km']:.1f}", f"{row['laps']:.2f}", str(row["revisits"]),
                      f"{100 * row['revisit_fraction']:.0f}")
    console.print(table)
    for row in rows:
        console.print(f"[bold]{row['name']}[/]: {row['description']}", highlight=False)
    console.print("revisits: stretches of frames within 50 m of where the ship was at least 120 s earlier "
                  "(%: share of such frames).")
