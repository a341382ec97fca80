"""``xpress-slam sweep``: the SLAM pipeline over a grid of config values and every sequence under ROOT."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.table import Table

from ..config import load_config
from ..config_base import deep_merge
from ..errors import XpressSlamError
from ..executor import Task
from ..io.run_folder import create_run_dir
from ..io.tables import counted, write_table
from ..sweep import load_grid, setting_table
from ..io.report import fmt
from .app import app, console, err_console, frame_overrides, run_tasks, say
from .options import (DEFAULT_OUT, FormatOption, FramesOption, JumpOption, OutOption, RootArgument,
                      SchedulerOption, TaskMemoryOption, WorkersOption)
from .slam import find_sequences, make_executor, outcome_row, slam_task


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
    grid = load_grid(grid_file)
    overrides = frame_overrides(frames, jump)
    load_config(config, overrides)  # the base config is valid before anything runs
    sequences, _ = find_sequences(root)  # the folders left out are warned about
    if not sequences:
        raise XpressSlamError(f"{root}: no sequence folders found")
    settings = grid.settings()
    configs = [load_config(config, deep_merge(overrides or {}, s.overrides())) for s in settings]
    with make_executor(workers, scheduler, task_memory) as executor:  # the cluster is up (or reached) first
        sweep_dir = create_run_dir(out, grid_file.stem, kind="sweep")  # <out>/<grid>/sweep/<time>
        shutil.copyfile(grid_file, sweep_dir / "grid.yaml")
        tasks = _sweep_tasks(sweep_dir, settings, configs, sequences, format, jump)
        console.print(f"{len(settings)} settings x {len(sequences)} sequences = {len(tasks)} runs")
        outcomes = run_tasks(executor, tasks, f"sweep {grid_file.name}")
    rows = [outcome_row(o, setting=o.task.labels["setting"],
                        **settings[k // len(sequences)].values) for k, o in enumerate(outcomes)]
    names = [p.name for p in sequences]
    per_setting = setting_table(settings, names, rows)
    run_paths = write_table(sweep_dir / "runs", rows)
    paths = write_table(sweep_dir / "settings", per_setting)
    from ..plotting.sweep import plot_sweep

    png = plot_sweep(sweep_dir / "sweep.png", [s.label for s in settings], names, rows,
                     title=f"sweep {grid_file.name} over {root.name}")
    table = _settings_table(f"sweep {grid_file.name}: {len(names)} sequences under {root}", per_setting)
    table.caption = f"means over the sequences that ran; per setting: {paths['md']}; every run: {run_paths['md']}; " \
                    f"plot: {png}"
    console.print(table)
    if executor.interrupted:
        say(err_console, "interrupted:", f"{counted(sum(o.ok for o in outcomes), 'finished run')} kept")
        raise typer.Exit(130)
    failed = [o for o in outcomes if o.status == "failed"]
    if failed:
        err_console.print(f"[bold red]{len(failed)} of {len(outcomes)} runs failed")
        raise typer.Exit(1)


def _sweep_tasks(sweep_dir: Path, settings: list, configs: list, sequences: list[Path], format: str | None,
                 jump: int) -> list[Task]:
    """One task per (setting, sequence), each making its run folder below its setting's folder."""
    for s in settings:
        (sweep_dir / "runs" / s.folder).mkdir(parents=True)
    return [Task(f"{s.folder}/{p.name}", slam_task, (p.resolve(), cfg, (sweep_dir / "runs" / s.folder).resolve(),
                                                      format, jump), {"sequence": p.name, "setting": s.label})
            for s, cfg in zip(settings, configs) for p in sequences]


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
