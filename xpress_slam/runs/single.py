"""Runs on one sequence: SLAM (``slam``), continuing an interrupted one (``resume``), odometry only
(``odometry``). Each opens the sequence, runs, writes its run folder and returns the result with it."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

from ..config import XpressSlamConfig, load_config
from ..datasets.filtered import with_clutter_filter
from ..errors import XpressSlamError
from ..evaluation.trajectory import TrajectoryMetrics, evaluate_run
from ..io.results import write_odometry_run
from ..io.run_folder import CHECKPOINT_FILE, RunFolder, write_atomically
from ..io.slam_results import write_slam_run
from ..odometry import OdometryPipeline, OdometryResult, check_usable_frames
from ..pipeline import SlamPipeline, SlamResult
from ..checkpoint import refused_global
from ..odometry.timed import TIMING_KEY, timed
from .base import QUIET, ConfigLike, Monitor, as_config, held, open_window

log = logging.getLogger(__name__)

DEFAULT_OUT = Path("results")
"""The root folder of run folders when none is given."""


@dataclass
class SlamRun:
    """A SLAM run: its result, its run folder and the frames the sequence (window) has."""

    result: SlamResult
    run_dir: Path
    sequence_frames: int

    @property
    def interrupted(self) -> bool:
        return self.result.interrupted


def slam(dataset_dir: str | Path, config: ConfigLike = None, out: str | Path = DEFAULT_OUT,
         format: str | None = None, jump: int = 0, monitor: Monitor = QUIET) -> SlamRun:
    """The SLAM pipeline on one sequence (from frame ``jump``), written into ``out/<sequence>/run/<time>/``.

    The run folder is checked before any computation. A stop request of ``monitor`` (Ctrl-C, SIGTERM or SIGHUP
    in the CLI) ends the run after the current frame: what is done and a checkpoint go into the run folder
    (``metrics.json``: ``interrupted``), and ``resume`` continues it. While the run folder is written, a
    further request waits for the end of the writing."""
    return _slam(Path(dataset_dir), as_config(config), Path(out), format, jump, None, monitor)


def resume(run_dir: str | Path, out: str | Path = DEFAULT_OUT, monitor: Monitor = QUIET) -> SlamRun:
    """Continue the interrupted SLAM run in ``run_dir`` (its sequence, config and reader) to the same result."""
    run_dir = Path(run_dir).resolve()
    dataset_dir, cfg, format = resume_settings(run_dir)
    return _slam(dataset_dir, cfg, Path(out), format, 0, run_dir, monitor)


def _slam(dataset_dir: Path, cfg: XpressSlamConfig, out: Path, format: str | None, jump: int,
          resume_dir: Path | None, monitor: Monitor) -> SlamRun:
    seq, cfg = timed(open_window(dataset_dir, cfg.dataset, format, jump), cfg)
    if resume_dir is not None:
        folder = RunFolder.reopen(resume_dir)
        checkpoint = read_checkpoint(resume_dir)
    else:
        folder, checkpoint = RunFolder.create(out, seq.name, "run"), None
    try:
        with monitor.interrupt() as stop:
            with monitor.progress(f"slam {seq.name}", len(seq)) as advance:
                if checkpoint is not None:
                    advance(int(checkpoint[1]))
                pipeline = SlamPipeline(cfg)
                result = pipeline.run(seq, progress=lambda n=1: advance(n, loops=pipeline.n_loops_so_far),
                                      stop=stop, resume=checkpoint[0] if checkpoint is not None else None)
                advance(0, loops=len(result.accepted))  # the loops settled after the last frame too
            result.source = {"path": str(Path(dataset_dir).resolve()), "format": format}
            result.timing = seq.metadata.get(TIMING_KEY)
            check_usable_frames(seq.name, result.n_frames, result.n_skipped, result.n_degenerate,
                                cfg.odometry.max_unusable_share, complete=not result.interrupted)
            with held(stop):
                run_dir = write_slam_run(out, result, cfg, folder)
                if result.checkpoint is not None:
                    write_atomically(run_dir / CHECKPOINT_FILE, result.checkpoint)
                elif not result.interrupted:
                    folder.remove_file(CHECKPOINT_FILE)
    except BaseException:
        if resume_dir is None:
            folder.abandon()
        else:
            folder.discard_staging()
        raise
    return SlamRun(result, run_dir, len(seq))


def read_checkpoint(run_dir: Path) -> tuple[bytes, int]:
    """(checkpoint bytes, frames done) of an interrupted run folder; XpressSlamError if there is none."""
    path = Path(run_dir) / CHECKPOINT_FILE
    if not path.is_file():
        raise XpressSlamError(f"{run_dir}: no {CHECKPOINT_FILE} (not an interrupted run, or it was completed)")
    metrics = Path(run_dir) / "metrics.json"
    done = json.loads(metrics.read_text()).get("n_frames", 0) if metrics.is_file() else 0
    data = path.read_bytes()
    try:
        refused = refused_global(data)  # before anything of it runs
    except ValueError as exc:
        raise XpressSlamError(f"{path}: {exc}") from None
    if refused is not None:
        raise XpressSlamError(f"{path}: refused to load: the pickle names {refused}, which no checkpoint of "
                              "xpress_slam holds (a crafted or foreign file?)")
    return data, int(done)


def resume_settings(run_dir: Path) -> tuple[Path, XpressSlamConfig, str | None]:
    """The sequence folder, effective config and reader of an interrupted run (from its run folder)."""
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


@dataclass
class OdometryRun:
    """An odometry-only run: its result, the metrics against GPS and truth (None without them), the
    evaluation's notes, its run folder and the frames the sequence (window) has."""

    sequence_name: str
    result: OdometryResult
    metrics: TrajectoryMetrics | None
    truth_metrics: TrajectoryMetrics | None
    run_dir: Path
    sequence_frames: int
    notes: list[str] = field(default_factory=list)


def odometry(dataset_dir: str | Path, config: ConfigLike = None, out: str | Path = DEFAULT_OUT,
             format: str | None = None, jump: int = 0, monitor: Monitor = QUIET) -> OdometryRun:
    """Radar odometry over one sequence (through the clutter front-end when it is enabled), scored
    against GPS, written into ``out/<sequence>/odometry/<time>/``. A stop request ends it after the
    current frame and writes the trajectory so far (``metrics.json``: ``interrupted``)."""
    cfg = as_config(config)
    seq, cfg = timed(open_window(dataset_dir, cfg.dataset, format, jump), cfg)
    seq = with_clutter_filter(seq, cfg.clutter_filter)
    folder = RunFolder.create(out, seq.name, "odometry")
    try:
        with monitor.interrupt() as stop:
            with monitor.progress(f"odometry {seq.name}", len(seq)) as advance:
                result = OdometryPipeline(cfg).run(seq, progress=advance, stop=stop)
            check_usable_frames(seq.name, result.n_frames, result.n_skipped, result.n_degenerate,
                                cfg.odometry.max_unusable_share, complete=not result.interrupted)
            with held(stop):
                ev = evaluate_run({"odometry": result.trajectory}, seq.gps, seq.geodetic_origin, seq.ground_truth,
                                  cfg.evaluation)
                metrics, truth_metrics = ev.gps.get("odometry"), ev.truth.get("odometry")
                run_dir = write_odometry_run(out, seq, result, cfg, metrics, truth_metrics, ev.geodetic_origin,
                                             folder)
    except BaseException:
        folder.abandon()
        raise
    return OdometryRun(seq.name, result, metrics, truth_metrics, run_dir, len(seq), list(ev.notes))
