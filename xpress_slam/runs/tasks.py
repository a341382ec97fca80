"""Runs of many tasks on an ``Executor``: ``batch`` (SLAM on every sequence under a folder) and
``sweep`` (SLAM for every setting of a parameter grid on every sequence). Each task writes its own
run folder and returns its summary row; the tables are the same whatever the parallelism."""

from __future__ import annotations

import logging
import os
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..config import XpressSlamConfig, load_config
from ..config_base import deep_merge
from ..datasets.registry import guess_format
from ..errors import ConfigError, XpressSlamError
from ..executor import (DEFAULT_TASK_MEMORY_BYTES, TASK_THREADS_ENV, Executor, Task, TaskOutcome, parse_memory,
                        worker_threads)
from ..io.report import write_batch_report
from ..io.run_folder import create_run_dir
from ..io.slam_results import write_slam_run
from ..io.tables import write_table
from ..odometry import check_usable_frames
from ..pipeline import SlamPipeline, SlamResult
from ..sweep import Setting, load_grid, setting_table
from ..odometry.timed import TIMING_KEY, timed
from .base import QUIET, ConfigLike, Monitor, as_config, open_window
from .single import DEFAULT_OUT

log = logging.getLogger(__name__)

TIMING_COLUMNS = ("fps", "run_dir")
"""Summary columns that depend on when and where a task ran (the rest is the same whatever the parallelism)."""


@dataclass
class TaskRun:
    """A run of tasks: one summary row per task (a failed or cancelled one with its status and error),
    the outcomes, the run's own folder and whether Ctrl-C cancelled the unfinished tasks."""

    rows: list[dict[str, Any]]
    outcomes: list[TaskOutcome]
    folder: Path
    interrupted: bool

    @property
    def failed(self) -> list[str]:
        """Keys of the tasks that failed (not the cancelled ones)."""
        return [o.task.key for o in self.outcomes if o.status == "failed"]


@dataclass
class BatchRun(TaskRun):
    """``batch``: plus the summary files (csv, md, json) beside the folder's report.html."""

    files: dict[str, Path]


@dataclass
class SweepRun(TaskRun):
    """``sweep``: plus the grid's settings, the sequence names, one row per setting (means over the
    sequences that ran), the files of both tables (``runs`` and ``settings``) and the plot."""

    settings: list[Setting]
    sequences: list[str]
    per_setting: list[dict[str, Any]]
    files: dict[str, dict[str, Path]]
    plot: Path


def batch(root: str | Path, config: ConfigLike = None, out: str | Path = DEFAULT_OUT, format: str | None = None,
          jump: int = 0, executor: Executor | None = None, monitor: Monitor = QUIET) -> BatchRun:
    """SLAM on every sequence folder under ``root`` (one task each, in name order), then one summary
    (CSV, Markdown, JSON and report.html) in a new folder under ``out/<root's name>/batch/``. ``executor``
    (default: one local worker process per core) is entered here; a broken sequence is a failed row, a
    sub-folder that is not a sequence a ``skipped`` one."""
    root, out, cfg = Path(root), Path(out), as_config(config)
    sequences, skipped = _sequences(root)
    tasks = [Task(p.name, slam_task, (p.resolve(), cfg, out.resolve(), format, jump), {"sequence": p.name})
             for p in sequences]
    with executor or make_executor() as ex:  # the cluster is up (or reached) first
        batch_dir = create_run_dir(out, root.resolve().name, kind="batch")  # <out>/<root>/batch/<time>
        outcomes = monitor.run_tasks(ex, tasks, f"batch {root}")
    rows = sorted([outcome_row(o) for o in outcomes]
                  + [{"sequence": p.name, "status": "skipped", "error": f"not a sequence folder: {why}"}
                     for p, why in skipped], key=lambda r: r["sequence"])
    # the summary rows are final here: every writer of the batch folder takes them from this point
    files = write_table(batch_dir / "summary", rows)
    write_batch_report(batch_dir, rows, title=f"batch: {root.name}")
    return BatchRun(rows, outcomes, batch_dir, ex.interrupted, files)


def sweep(grid_file: str | Path, root: str | Path, config: str | Path | None = None, out: str | Path = DEFAULT_OUT,
          format: str | None = None, jump: int = 0, overrides: dict[str, Any] | None = None,
          executor: Executor | None = None, monitor: Monitor = QUIET) -> SweepRun:
    """SLAM for every setting of the grid in ``grid_file`` (the cross product of its value lists, each
    overriding the YAML file ``config`` and then ``overrides``) on every sequence under ``root``; writes
    runs.csv/.md, settings.csv/.md, sweep.png, grid.yaml and every run folder (runs/<setting>/<sequence>/)
    into a new folder under ``out/<grid file's name>/sweep/``."""
    grid_file, root, out = Path(grid_file), Path(root), Path(out)
    grid = load_grid(grid_file)
    load_config(config, overrides)  # the base config is valid before anything runs
    sequences, _ = _sequences(root)  # (the folders left out are warned about)
    settings = grid.settings()
    configs = [load_config(config, deep_merge(overrides or {}, s.overrides())) for s in settings]
    with executor or make_executor() as ex:  # the cluster is up (or reached) first
        sweep_dir = create_run_dir(out, grid_file.stem, kind="sweep")  # <out>/<grid>/sweep/<time>
        shutil.copyfile(grid_file, sweep_dir / "grid.yaml")
        tasks = _sweep_tasks(sweep_dir, settings, configs, sequences, format, jump)
        log.info("%d settings x %d sequences = %d runs", len(settings), len(sequences), len(tasks))
        outcomes = monitor.run_tasks(ex, tasks, f"sweep {grid_file.name}")
    rows = [outcome_row(o, setting=o.task.labels["setting"], **settings[k // len(sequences)].values)
            for k, o in enumerate(outcomes)]
    names = [p.name for p in sequences]
    per_setting = setting_table(settings, names, rows)
    files = {"runs": write_table(sweep_dir / "runs", rows), "settings": write_table(sweep_dir / "settings", per_setting)}
    from ..plotting.sweep import plot_sweep

    png = plot_sweep(sweep_dir / "sweep.png", [s.label for s in settings], names, rows,
                     title=f"sweep {grid_file.name} over {root.name}")
    return SweepRun(rows, outcomes, sweep_dir, ex.interrupted, settings, names, per_setting, files, png)


def _sweep_tasks(sweep_dir: Path, settings: list[Setting], configs: list[XpressSlamConfig], sequences: list[Path],
                 format: str | None, jump: int) -> list[Task]:
    """One task per (setting, sequence), each making its run folder below its setting's folder."""
    for s in settings:
        (sweep_dir / "runs" / s.folder).mkdir(parents=True)
    return [Task(f"{s.folder}/{p.name}", slam_task, (p.resolve(), cfg, (sweep_dir / "runs" / s.folder).resolve(),
                                                      format, jump), {"sequence": p.name, "setting": s.label})
            for s, cfg in zip(settings, configs) for p in sequences]


def find_sequences(root: Path) -> tuple[list[Path], list[tuple[Path, str]]]:
    """Sub-folders of ``root`` (one level) that a reader recognises, sorted by name; and the others with why
    not (each warned about: a folder left out is never silent). Hidden folders are not looked at."""
    if not root.is_dir():
        raise XpressSlamError(f"{root}: not a folder")
    found, skipped = [], []
    for p in sorted(root.iterdir()):
        if not p.is_dir() or p.name.startswith("."):
            continue
        try:
            guess_format(p)
        except XpressSlamError as exc:
            why = str(exc).removeprefix(f"{p}: ")
            log.warning("%s: skipped, not a sequence folder (%s)", p, why)
            skipped.append((p, why))
            continue
        found.append(p)
    return found, skipped


def _sequences(root: Path) -> tuple[list[Path], list[tuple[Path, str]]]:
    sequences, skipped = find_sequences(root)
    if not sequences:
        raise XpressSlamError(f"{root}: no sequence folders found")
    return sequences, skipped


def summary_row(result: SlamResult, run_dir: Path) -> dict[str, Any]:
    """The headline numbers of one run: a row of the batch and sweep tables."""
    mo, mc = result.metrics_odometry, result.metrics_optimized
    return {
        "sequence": result.sequence_name, "status": "ok", "frames": result.n_frames,
        "skipped": result.n_skipped, "degenerate": result.n_degenerate,
        "fps": result.frames_per_second, "loops_accepted": len(result.accepted),
        "candidates": len(result.candidates), "wrong_loops": result.n_wrong_loops,
        "loop_recall_pct": None if result.loop_recall is None else 100.0 * result.loop_recall,
        "ate_odometry_m": mo.ate_rmse_m if mo else None, "ate_loop_closed_m": mc.ate_rmse_m if mc else None,
        "ate_reduction_pct": result.ate_reduction_pct,
        "drift_odometry_pct": mo.drift_pct if mo else None, "drift_loop_closed_pct": mc.drift_pct if mc else None,
        "run_dir": str(run_dir), "error": "",
    }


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


def make_executor(workers: int | None = None, scheduler: str | None = None,
                  task_memory: str | None = None) -> Executor:
    """The executor of ``workers`` (default: one per core) / ``scheduler`` / ``task_memory`` (e.g. "3GB")
    and the environment's XPRESS_SLAM_TASK_THREADS."""
    memory = parse_memory(task_memory) if task_memory is not None else DEFAULT_TASK_MEMORY_BYTES
    threads = os.environ.get(TASK_THREADS_ENV, "1")
    if not threads.isdigit():
        raise ConfigError(f"{TASK_THREADS_ENV}={threads!r}: give a number of cores (0 = not pinned)")
    return Executor(workers=workers, scheduler=scheduler, threads_per_task=int(threads), task_memory_bytes=memory)
