"""``xpress-slam run`` (the full SLAM pipeline on one sequence), ``demo`` and ``batch``."""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any, Optional

import typer
from rich.table import Table

from ..config import XpressSlamConfig, load_config
from ..datasets.registry import guess_format
from ..errors import ConfigError, XpressSlamError
from ..executor import (DEFAULT_TASK_MEMORY_BYTES, TASK_THREADS_ENV, Executor, Task, TaskOutcome, parse_memory,
                        worker_threads)
from ..io.report import fmt, slam_summary_rows, write_batch_report
from ..io.run_folder import CHECKPOINT_FILE, RunFolder, create_run_dir, write_atomically
from ..io.slam_results import write_slam_run
from ..io.tables import write_table
from ..odometry import check_usable_frames
from ..odometry.timed import TIMING_KEY, timed
from ..pipeline import SlamPipeline, SlamResult
from .app import (RunInterrupted, app, console, err_console, frame_overrides, graceful_interrupt, open_window,
                  progress_bar, run_tasks)
from .options import (DEFAULT_OUT, ConfigOption, FormatOption, FramesOption, JumpOption, OutOption,
                      RootArgument, SchedulerOption, TaskMemoryOption, WorkersOption)

log = logging.getLogger(__name__)


def run_one(dataset_dir: Path, cfg: XpressSlamConfig, out: Path, format: str | None = None,
            jump: int = 0, resume_dir: Path | None = None) -> tuple[SlamResult, Path]:
    """Open (from frame ``jump``), make the run folder (checked before any computation), run with a progress bar (frames/s, loops so far),
    write it.

    Ctrl-C stops after the current frame: what is done and a checkpoint go into the run folder
    (``metrics.json``: ``interrupted``), then ``RunInterrupted`` says how to resume. ``resume_dir``
    continues such a run in its own folder.
    """
    seq, cfg = timed(open_window(dataset_dir, cfg.dataset, format, jump), cfg)
    if resume_dir is not None:
        folder = RunFolder.reopen(resume_dir)
        checkpoint = read_checkpoint(resume_dir)
    else:
        folder, checkpoint = RunFolder.create(out, seq.name, "run"), None
    try:
        with progress_bar(f"slam {seq.name}", len(seq)) as advance, graceful_interrupt() as stop:
            if checkpoint is not None:
                advance(int(checkpoint[1]))
            pipeline = SlamPipeline(cfg)
            result = pipeline.run(seq, progress=lambda n=1: advance(n, loops=pipeline.n_loops_so_far), stop=stop,
                                  resume=checkpoint[0] if checkpoint is not None else None)
        result.source = {"path": str(Path(dataset_dir).resolve()), "format": format}
        result.timing = seq.metadata.get(TIMING_KEY)
        check_usable_frames(seq.name, result.n_frames, result.n_skipped, result.n_degenerate,
                            cfg.odometry.max_unusable_share, complete=not result.interrupted)
        run_dir = write_slam_run(out, result, cfg, folder)
    except BaseException:
        if resume_dir is None:
            folder.abandon()
        else:
            folder.discard_staging()
        raise
    if result.checkpoint is not None:
        write_atomically(run_dir / CHECKPOINT_FILE, result.checkpoint)
    elif not result.interrupted:
        folder.remove_file(CHECKPOINT_FILE)
    if result.interrupted:
        how = (f"; continue with: xpress-slam run --resume {run_dir}" if result.checkpoint is not None
               else " (stopped inside a frame: no checkpoint)")
        console.print(result_table(result, run_dir))
        raise RunInterrupted(f"{result.n_frames} of {len(seq)} frames done, results in {run_dir}{how}")
    return result, run_dir


def read_checkpoint(run_dir: Path) -> tuple[bytes, int]:
    """(checkpoint bytes, frames done) of an interrupted run folder; XpressSlamError if there is none."""
    import json

    path = Path(run_dir) / CHECKPOINT_FILE
    if not path.is_file():
        raise XpressSlamError(f"{run_dir}: no {CHECKPOINT_FILE} (not an interrupted run, or it was completed)")
    metrics = Path(run_dir) / "metrics.json"
    done = json.loads(metrics.read_text()).get("n_frames", 0) if metrics.is_file() else 0
    return path.read_bytes(), int(done)


def resume_settings(run_dir: Path) -> tuple[Path, XpressSlamConfig, str | None]:
    """The sequence folder, effective config and reader of an interrupted run (from its run folder)."""
    import json

    run_dir = Path(run_dir)
    metrics, config = run_dir / "metrics.json", run_dir / "config.yaml"
    if not metrics.is_file() or not config.is_file():
        raise XpressSlamError(f"{run_dir}: not a run folder (no metrics.json and config.yaml)")
    data = json.loads(metrics.read_text())
    if not data.get("interrupted"):
        raise XpressSlamError(f"{run_dir}: the run was not interrupted; nothing to resume")
    source = data.get("source") or {}
    if not source.get("path"):
        raise XpressSlamError(f"{run_dir}/metrics.json: no source sequence recorded; cannot resume")
    return Path(source["path"]), load_config(config), source.get("format")


def result_table(result: SlamResult, run_dir: Path | None = None) -> Table:
    """Odometry-only against loop-closed, plus the loop and timing counts; one value per cell."""
    table = Table(title=f"SLAM: {result.sequence_name}", header_style="bold")
    table.add_column("quantity")
    table.add_column("odometry only", justify="right")
    table.add_column("loop-closed", justify="right")
    for row in slam_summary_rows(result):
        table.add_row(*row)
    if run_dir is not None:
        table.caption = f"results in {run_dir} (open report.html)"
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
    <out>/<sequence>/run/<time>/ (plus a 'latest' link). Ctrl-C keeps what is done and a checkpoint there;
    --resume continues it to the same result.

    Examples:

      xpress-slam run data/single_island --out results

      xpress-slam run data/single_island --jump 100 --frames 200 --config my.yaml

      xpress-slam run --resume results/single_island/run/latest

      xpress-slam run data/island_expedition data/single_island data/twins_island --out results
    """
    if dataset_dirs and len(dataset_dirs) > 1:
        if resume is not None:
            raise XpressSlamError("--resume continues a single-session run; give one DATASET_DIR or none")
        from .multisession import run_multi_session

        run_multi_session(dataset_dirs, load_config(config, frame_overrides(frames, jump)), out, format, jump)
        return
    dataset_dir = dataset_dirs[0] if dataset_dirs else None
    if resume is not None:
        if dataset_dir is not None or config is not None or frames is not None or jump:
            raise XpressSlamError("--resume takes the sequence, config and frames of the interrupted run; "
                                  "give no DATASET_DIR, --config, --frames or --jump with it")
        dataset_dir, cfg, format = resume_settings(resume)
        result, run_dir = run_one(dataset_dir, cfg, out, format, resume_dir=resume.resolve())
    else:
        if dataset_dir is None:
            raise XpressSlamError("give a sequence folder (DATASET_DIR) or --resume RUN_DIR")
        cfg = load_config(config, frame_overrides(frames, jump))
        result, run_dir = run_one(dataset_dir, cfg, out, format, jump)
    console.print(result_table(result, run_dir))


DEMO_CACHE_VERSION = 3
"""Bumped when simulated sequences change (2: radar_meta.yaml declares the pulse length; 3: the demo
route is a hairpin out to open water); an older cached demo sequence is simulated again."""


CACHE_ENV = "XPRESS_SLAM_CACHE"
"""Environment variable naming the folder of the demo's simulated sequences (default: the user cache
folder, ``$XDG_CACHE_HOME/xpress_slam`` or ``.cache/xpress_slam`` in the home folder)."""


def cache_root() -> Path:
    import os

    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = Path(os.environ["XDG_CACHE_HOME"]) if os.environ.get("XDG_CACHE_HOME") else Path.home() / ".cache"
    return base / "xpress_slam"


def demo_cache_dir(seed: int, n_frames: int | None) -> Path:
    suffix = f"-{n_frames}" if n_frames else ""
    return cache_root() / f"demo-{seed}{suffix}"


def ensure_demo_sequence(cache: Path, seed: int, n_frames: int | None) -> Path:
    """Simulate the default scenario into ``cache/<scenario>`` unless a complete copy is already there.

    A ``.complete`` marker is written only after the simulation finished, so an interrupted one is
    simulated again from scratch.
    """
    import shutil

    from ..simulation import DEFAULT_SCENARIO, SCENARIOS, simulate_to_folder

    folder = cache / DEFAULT_SCENARIO
    marker = cache / ".complete"
    if marker.is_file() and folder.is_dir() and f"cache={DEMO_CACHE_VERSION}" in marker.read_text().split():
        console.print(f"using the simulated sequence in {folder}")
        return folder
    if folder.exists():
        shutil.rmtree(folder)  # an interrupted simulation of ours
    cache.mkdir(parents=True, exist_ok=True)
    total = n_frames or SCENARIOS[DEFAULT_SCENARIO].n_frames
    with progress_bar(f"simulating {DEFAULT_SCENARIO}", total) as advance:
        folder = Path(simulate_to_folder(DEFAULT_SCENARIO, folder, seed=seed, n_frames=n_frames, progress=advance))
    marker.write_text(f"{DEFAULT_SCENARIO} seed={seed} frames={n_frames} cache={DEMO_CACHE_VERSION}\n")
    return folder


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
    folder = ensure_demo_sequence(demo_cache_dir(seed, frames), seed, frames)
    cfg = load_config(config)
    result, run_dir = run_one(folder, cfg, out)
    console.print(result_table(result, run_dir))


def find_sequences(root: Path) -> list[Path]:
    """Sub-folders of ``root`` (one level) that a reader recognises, sorted by name."""
    if not root.is_dir():
        raise XpressSlamError(f"{root}: not a folder")
    found = []
    for p in sorted(root.iterdir()):
        if not p.is_dir() or p.name.startswith("."):
            continue
        try:
            guess_format(p)
        except XpressSlamError:
            continue
        found.append(p)
    return found


def summary_row(result: SlamResult, run_dir: Path) -> dict[str, Any]:
    """The headline numbers of one run: a row of the batch and sweep tables."""
    mo, mc = result.metrics_odometry, result.metrics_optimized
    return {
        "sequence": result.sequence_name, "status": "ok", "frames": result.n_frames,
        "skipped": result.n_skipped, "degenerate": result.n_degenerate,
        "fps": result.frames_per_second, "loops_accepted": len(result.accepted),
        "candidates": len(result.candidates), "wrong_loops": result.n_wrong_loops,
        "loop_recall": result.loop_recall,
        "ate_odometry_m": mo.ate_rmse_m if mo else None, "ate_loop_closed_m": mc.ate_rmse_m if mc else None,
        "ate_reduction_pct": result.ate_reduction_pct,
        "drift_odometry_pct": mo.drift_pct if mo else None, "drift_loop_closed_pct": mc.drift_pct if mc else None,
        "run_dir": str(run_dir), "error": "",
    }


TIMING_COLUMNS = ("fps", "run_dir")
"""Summary columns that depend on when and where a task ran (the rest is the same whatever the parallelism)."""


def task_config(cfg: XpressSlamConfig) -> XpressSlamConfig:
    """The config a task runs with: on a Dask worker its own cores only - KISS-ICP's threads capped and the
    loop verification in the task's process (the same loops: results are taken in keyframe order)."""
    threads = worker_threads()
    if threads is None:
        return cfg
    cfg = cfg.model_copy(deep=True)
    cfg.backend.verification_workers = 0  # (a worker process may not start processes of its own)
    if threads > 0:
        cap = cfg.odometry.max_threads
        cfg.odometry.max_threads = threads if cap == 0 else min(cap, threads)
    return cfg


def slam_task(dataset_dir: Path, cfg: XpressSlamConfig, out: Path, format: str | None = None,
              jump: int = 0) -> dict[str, Any]:
    """One task of ``batch`` and ``sweep``: the SLAM pipeline on one sequence folder (from frame ``jump``),
    its run folder written under ``out``; returns only the summary row. A sequence whose frames are
    mostly unusable fails as a task."""
    cfg = task_config(cfg)
    seq, cfg = timed(open_window(dataset_dir, cfg.dataset, format, jump), cfg)
    result = SlamPipeline(cfg).run(seq)
    result.timing = seq.metadata.get(TIMING_KEY)
    check_usable_frames(seq.name, result.n_frames, result.n_skipped, result.n_degenerate,
                        cfg.odometry.max_unusable_share, complete=True)
    run_dir = write_slam_run(out, result, cfg)
    return summary_row(result, run_dir)


def outcome_row(outcome: TaskOutcome, **labels: Any) -> dict[str, Any]:
    """A task's summary row, or the row of a failed / cancelled one (its status and error)."""
    if outcome.ok:
        return {**labels, **outcome.value}
    return {**labels, "sequence": outcome.task.labels.get("sequence", outcome.task.key),
            "status": outcome.status, "error": outcome.error}


def make_executor(workers: int | None, scheduler: str | None, task_memory: str | None) -> Executor:
    """The executor of --workers / --scheduler / --task-memory (and XPRESS_SLAM_TASK_THREADS)."""
    memory = parse_memory(task_memory) if task_memory is not None else DEFAULT_TASK_MEMORY_BYTES
    threads = os.environ.get(TASK_THREADS_ENV, "1")
    if not threads.isdigit():
        raise ConfigError(f"{TASK_THREADS_ENV}={threads!r}: give a number of cores (0 = not pinned)")
    return Executor(workers=workers, scheduler=scheduler, threads_per_task=int(threads), task_memory_bytes=memory)


def summary_table(title: str, rows: list[dict[str, Any]]) -> Table:
    """The batch results table: status, frames, loops, loop recall and ATE of every sequence; one value per cell."""
    table = Table(title=title, header_style="bold")
    cols = ("sequence", "status", "frames", "skipped", "degen.", "loops", "candidates", "wrong", "recall (%)",
            "ATE odo (m)", "ATE closed (m)", "reduction (%)")
    for col in cols:
        table.add_column(col, justify="left" if col in ("sequence", "status") else "right")
    for r in rows:
        ok = r["status"] == "ok"
        cell = (lambda key, digits=2: fmt(r.get(key), digits)) if ok else (lambda key, digits=2: "")
        recall = r.get("loop_recall")
        table.add_row(r["sequence"], r["status"], cell("frames", 0), cell("skipped", 0), cell("degenerate", 0),
                      cell("loops_accepted", 0), cell("candidates", 0), cell("wrong_loops", 0),
                      fmt(100 * recall, 1) if ok and recall is not None else "",
                      cell("ate_odometry_m"), cell("ate_loop_closed_m"), cell("ate_reduction_pct", 1))
    return table


def write_batch_summary(batch_dir: Path, rows: list[dict[str, Any]], title: str = "batch") -> dict[str, Path]:
    """The batch folder's files from the final summary rows: summary.csv/.md/.json and report.html."""
    paths = write_table(batch_dir / "summary", rows)
    write_batch_report(batch_dir, rows, title=title)
    return paths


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
    report, in a new folder under <out>/batch/batch/).

    The table is the same whatever --workers / --scheduler: same rows in the same (name) order, same
    numbers (but frames per second). A broken sequence is reported and skipped, and the exit code is
    1 when any sequence failed. Ctrl-C cancels the sequences not finished and keeps the finished ones.

    Examples:

      xpress-slam batch data --out results                       # one worker process per core

      xpress-slam batch data --workers 1                         # in this process, one after the other

      xpress-slam batch data --scheduler tcp://head-node:8786    # an existing Dask cluster
    """
    cfg = load_config(config, frame_overrides(frames, jump))
    sequences = find_sequences(root)
    if not sequences:
        raise XpressSlamError(f"{root}: no sequence folders found")
    tasks = [Task(p.name, slam_task, (p.resolve(), cfg, out.resolve(), format, jump), {"sequence": p.name})
             for p in sequences]
    with make_executor(workers, scheduler, task_memory) as executor:  # the cluster is up (or reached) first
        batch_dir = create_run_dir(out, "batch", kind="batch")
        outcomes = run_tasks(executor, tasks, f"batch {root}")
    rows = [outcome_row(o) for o in outcomes]
    # the summary rows are final here: every writer of the batch folder takes them from this point
    paths = write_batch_summary(batch_dir, rows, title=f"batch: {root.name}")

    table = summary_table(f"batch: {root}", rows)
    table.caption = f"summary: {paths['csv']}, {paths['md']} and {batch_dir / 'report.html'}"
    console.print(table)
    if executor.interrupted:
        done = sum(o.ok for o in outcomes)
        err_console.print(f"[bold red]interrupted:[/] {done} finished sequence(s) kept, the rest cancelled")
        raise typer.Exit(130)
    failed = [o.task.key for o in outcomes if o.status == "failed"]
    if failed:
        err_console.print(f"[bold red]{len(failed)} of {len(outcomes)} sequences failed:[/] {', '.join(failed)}")
        raise typer.Exit(1)
