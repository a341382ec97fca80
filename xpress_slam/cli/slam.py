"""``xpress-slam run`` (the full SLAM pipeline on one sequence), ``demo`` and ``batch``: parsing and
printing around ``xpress_slam.runs``."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional

import typer
from rich.table import Table

from .. import runs
from ..config import load_config
from ..errors import XpressSlamError
from ..io.report import fmt, slam_summary_rows
from ..pipeline import SlamResult
from ..io.tables import counted
from .app import StopFlag, app, cli_monitor, console, err_console, frame_overrides, plain, say
from .options import (DEFAULT_OUT, ConfigOption, FormatOption, FramesOption, JumpOption, OutOption,
                      RootArgument, SchedulerOption, TaskMemoryOption, WorkersOption)


def result_table(result: SlamResult) -> Table:
    """Odometry-only against loop-closed, plus the loop and timing counts; one value per cell."""
    table = Table(title=f"SLAM: {result.sequence_name}", header_style="bold")
    table.add_column("quantity")
    table.add_column("odometry only", justify="right")
    table.add_column("loop-closed", justify="right")
    for row in slam_summary_rows(result):
        table.add_row(*row)
    return table


@app.command("run")
def run_cmd(
    dataset_dirs: Optional[list[Path]] = typer.Argument(
        None, help="Sequence folder (MOANA layout, the simulator's, Pohang, ...); not with --resume. Several "
                   "folders: one multi-session map of them (the first fixes the frame)."),
    config: ConfigOption = None,
    out: OutOption = DEFAULT_OUT,
    format: FormatOption = None,
    frames: FramesOption = None, jump: JumpOption = 0,
    resume: Optional[Path] = typer.Option(
        None, "--resume", help="Continue the interrupted run in this run folder (its sequence and config)."),
) -> None:
    """Radar SLAM on one sequence: odometry, XPRESS loop candidates, ICP verification, pose graph. Several
    sequences: each runs alone, then inter-session loops join them into one pose graph (docs/multi_session.md).

    Writes report.html, odometry / loop-closed / GPS poses (TUM, KITTI), tracks (GeoJSON, GPX), the map
    (PLY, PNG, GeoTIFF), loops.csv, graph.g2o, metrics.json, the effective config and PNG plots into
    <out>/<sequence>/run/<time>/ (plus a 'latest' link). Ctrl-C (or SIGTERM, SIGHUP) keeps what is done and a
    checkpoint there; --resume continues it to the same result.

    Examples:

      xpress-slam run data/single_island --out results

      xpress-slam run data/single_island --jump 100 --frames 200 --config my.yaml

      xpress-slam run --resume results/single_island/run/2026-01-31_12-00-00

      xpress-slam run data/island_expedition data/single_island data/twins_island --out results
    """
    if dataset_dirs and len(dataset_dirs) > 1:
        if resume is not None:
            raise XpressSlamError("--resume continues a single-session run; give one DATASET_DIR or none")
        from .multisession import print_multi_session

        print_multi_session(runs.multi_session(dataset_dirs, load_config(config, frame_overrides(frames, jump)), out,
                                               format, jump, cli_monitor()))
        return
    dataset_dir = dataset_dirs[0] if dataset_dirs else None
    if resume is not None:
        if dataset_dir is not None or config is not None or frames is not None or jump:
            raise XpressSlamError("--resume takes the sequence, config and frames of the interrupted run; "
                                  "give no DATASET_DIR, --config, --frames or --jump with it")
        stop = StopFlag()
        print_slam_run(runs.resume(resume, out, cli_monitor(stop)), stop)
        return
    if dataset_dir is None:
        raise XpressSlamError("give a sequence folder (DATASET_DIR) or --resume RUN_DIR")
    stop = StopFlag()
    print_slam_run(runs.slam(dataset_dir, load_config(config, frame_overrides(frames, jump)), out, format, jump,
                             cli_monitor(stop)), stop)


def print_slam_run(run: runs.SlamRun, stop: StopFlag) -> None:
    """The results table and where they are (a path on a line of its own, never wrapped mid-name); for an
    interrupted run (or one a signal asked to stop while it was written) the ``RunInterrupted`` of ``stop``'s
    signal, saying where the run is and how to resume it."""
    console.print(result_table(run.result))
    say(console, "results in", f"{run.run_dir} (open report.html)", style="bold")
    if run.interrupted:
        how = (f"; continue with: xpress-slam run --resume {run.run_dir}" if run.result.checkpoint is not None
               else " (stopped inside a frame: no checkpoint)")
        raise stop.interrupted(f"{run.result.n_frames} of {run.sequence_frames} frames done, results in "
                               f"{run.run_dir}{how}")
    if stop():
        raise stop.interrupted(f"the run was complete and is written: results in {run.run_dir}")


@app.command("demo")
def demo_cmd(
    out: OutOption = DEFAULT_OUT,
    seed: int = typer.Option(0, "--seed", help="Simulation seed."),
    frames: Optional[int] = typer.Option(None, "--frames", "-n", min=2, help="Simulate only this many frames."),
    config: ConfigOption = None,
) -> None:
    """Simulate the default scenario (kept in the user cache folder, or in $XPRESS_SLAM_CACHE) and run the
    full SLAM pipeline on it.

    Example: xpress-slam demo --out results
    """
    stop = StopFlag()
    print_slam_run(runs.demo(out, seed, frames, config, cli_monitor(stop)), stop)


SUMMARY_COLUMNS = (("frames", "frames", 0), ("loops_accepted", "loops", 0), ("wrong_loops", "wrong", 0),
                   ("loop_recall_pct", "recall\n%", 1), ("ate_odometry_m", "ATE\nodo m", 2),
                   ("ate_loop_closed_m", "ATE\nclosed m", 2), ("ate_reduction_pct", "ATE\ncut %", 1))
"""The console table's numbers (key, header, digits); every column of a row is in summary.csv. Few, with
two-line headers, so that names and values stay whole on an 80-column terminal (no cell is ever cut)."""


def summary_table(title: str, rows: list[dict[str, Any]]) -> Table:
    """The batch results table: status, frames, loops, loop recall and ATE of every sequence; one value per cell."""
    table = Table(title=title, header_style="bold", box=None, padding=(0, 1, 0, 0))
    table.add_column("sequence", overflow="fold")  # a long name folds onto a second line, never cut
    table.add_column("status", no_wrap=True)
    for _, header, _ in SUMMARY_COLUMNS:
        table.add_column(header, justify="right", no_wrap=True)
    for r in rows:
        ok = r["status"] == "ok"
        table.add_row(plain(r["sequence"]), r["status"],
                      *[fmt(r.get(key), digits) if ok else "" for key, _, digits in SUMMARY_COLUMNS])
    return table


@app.command("batch")
def batch_cmd(
    root: RootArgument,
    config: ConfigOption = None,
    out: OutOption = DEFAULT_OUT,
    format: FormatOption = None,
    frames: FramesOption = None, jump: JumpOption = 0,
    workers: WorkersOption = None, scheduler: SchedulerOption = None, task_memory: TaskMemoryOption = None,
) -> None:
    """The SLAM pipeline on every sequence folder under ROOT, in parallel (one task per sequence, each
    writing its own run folder), then one summary (CSV, Markdown and report.html linking each sequence's
    report, in a new folder under <out>/<ROOT's name>/batch/).

    The table is the same whatever --workers / --scheduler: same rows in the same (name) order, same
    numbers (but frames per second). A broken sequence is reported and skipped, and the exit code is
    1 when any sequence failed. Ctrl-C cancels the sequences not finished and keeps the finished ones.

    Examples:

      xpress-slam batch data --out results                       # one worker process per core

      xpress-slam batch data --workers 1                         # in this process, one after the other

      xpress-slam batch data --scheduler tcp://head-node:8786    # an existing Dask cluster
    """
    cfg = load_config(config, frame_overrides(frames, jump))
    run = runs.batch(root, cfg, out, format, jump, runs.make_executor(workers, scheduler, task_memory), cli_monitor())
    console.print(summary_table(f"batch: {root}", run.rows))
    say(console, "summary:", f"{run.files['csv']}, {run.files['md']} and {run.folder / 'report.html'}",
        style="bold")
    exit_on_failures(run, "sequence")


def exit_on_failures(run: runs.BatchRun | runs.SweepRun, what: str) -> None:
    """Exit code 130 when Ctrl-C cancelled tasks, 1 when a task failed (both said in one line)."""
    if run.interrupted:
        done = sum(o.ok for o in run.outcomes)
        say(err_console, "interrupted:", f"{counted(done, f'finished {what}')} kept, the rest cancelled")
        raise typer.Exit(130)
    if run.failed:
        say(err_console, f"{len(run.failed)} of {counted(len(run.outcomes), what)} failed:", ", ".join(run.failed))
        raise typer.Exit(1)
