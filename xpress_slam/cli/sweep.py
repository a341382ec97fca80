"""``xpress-slam sweep``: the SLAM pipeline over a grid of config values and every sequence under ROOT."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.table import Table

from .. import runs
from ..io.report import fmt
from .app import app, cli_monitor, console, frame_overrides
from .options import (DEFAULT_OUT, FormatOption, FramesOption, JumpOption, OutOption, RootArgument,
                      SchedulerOption, TaskMemoryOption, WorkersOption)
from .slam import exit_on_failures


@app.command("sweep")
def sweep_cmd(
    grid_file: Annotated[Path, typer.Argument(help="YAML grid: 'grid:' mapping config fields (dotted paths) to values.")],
    root: RootArgument,
    config: Optional[Path] = typer.Option(None, "--config", "-c", help="Base config the grid values override."),
    out: OutOption = DEFAULT_OUT,
    format: FormatOption = None,
    frames: FramesOption = None, jump: JumpOption = 0,
    workers: WorkersOption = None, scheduler: SchedulerOption = None, task_memory: TaskMemoryOption = None,
) -> None:
    """The full SLAM pipeline for every setting of a parameter grid (the cross product of its value lists)
    on every sequence under ROOT: one task per (setting, sequence), in parallel as in `batch`.

    Writes into <out>/<grid file's name>/sweep/<time>/ (plus a latest link): runs.csv/.md (one row per setting and sequence), settings.csv/.md
    (per setting: the mean headline metrics and the loop-closed ATE of each sequence), sweep.png,
    grid.yaml, and every run folder under runs/<setting>/<sequence>/. Exit code 1 when a task failed.

    Examples:

      xpress-slam sweep configs/sweep_table3_grid.yaml data/ --out results

      xpress-slam sweep configs/sweep_kernels_grid.yaml data/ --scheduler tcp://head-node:8786
    """
    run = runs.sweep(grid_file, root, config, out, format, jump, frame_overrides(frames, jump),
                     runs.make_executor(workers, scheduler, task_memory), cli_monitor())
    table = _settings_table(f"sweep {grid_file.name}: {len(run.sequences)} sequences under {root}", run.per_setting)
    table.caption = (f"means over the sequences that ran; per setting: {run.files['settings']['md']}; "
                     f"every run: {run.files['runs']['md']}; plot: {run.plot}")
    console.print(table)
    exit_on_failures(run, "run")


def _settings_table(title: str, per_setting: list[dict]) -> Table:
    """Per setting: runs ok / failed and the mean headline metrics; one value per cell."""
    table = Table(title=title, header_style="bold")
    for col in ("setting", "ok / failed", "ATE closed (m)", "ATE odo (m)", "loops", "wrong", "recall (%)"):
        table.add_column(col, justify="left" if col == "setting" else "right")
    for r in per_setting:
        table.add_row(r["setting"], f"{r['sequences_ok']} / {r['sequences_failed']}", fmt(r["mean_ate_loop_closed_m"]),
                      fmt(r["mean_ate_odometry_m"]), fmt(r["mean_loops_accepted"], 1),
                      fmt(r["mean_wrong_loops"], 1), fmt(r.get("mean_loop_recall_pct"), 1))
    return table
