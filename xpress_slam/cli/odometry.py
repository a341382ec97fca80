"""``xpress-slam odometry`` (radar odometry over a sequence, scored against GPS) and ``xpress-slam evaluate``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from .. import runs
from ..config import load_config
from ..datasets.registry import open_sequence
from ..errors import DataError
from ..evaluation.trajectory import EvaluationError, default_origin, evaluate_trajectory
from ..io.report import fmt
from ..io.tables import write_json
from ..io.trajectory_files import read_tum
from ..odometry import OdometryResult
from .app import StopFlag, app, cli_monitor, console, frame_overrides, say
from .options import (DEFAULT_OUT, ConfigOption, DatasetArgument, FormatOption, FramesOption, JumpOption,
                      OutOption)


def _metrics_rows(table: Table, label: str, m) -> None:
    """One value per cell: a row per number."""
    for name, s in m.ate_by_alignment.items():
        table.add_row(f"{label}: ATE RMSE, {name} (m)", fmt(s["rmse_m"]))
    for what, value in (("mean", m.ate_mean_m), ("median", m.ate_median_m), ("max", m.ate_max_m)):
        table.add_row(f"{label}: ATE {what}, {m.alignment} (m)", fmt(value))
    table.add_row(f"{label}: drift (%)", fmt(m.drift_pct))
    table.add_row(f"{label}: drift (deg/100 m)", fmt(m.drift_deg_per_100m, 3))
    for s in m.segments:
        if s.n_segments:
            table.add_row(f"{label}: drift over {s.length_m:.0f} m (%)", fmt(s.drift_pct))
    table.add_row(f"{label}: frames used", str(m.n_frames_used))
    table.add_row(f"{label}: frames without reference", str(m.n_frames_without_gps))
    table.add_row(f"{label}: distance (km)", f"{m.path_length_m / 1000.0:.2f}")


@app.command("odometry")
def odometry_cmd(
    dataset_dir: DatasetArgument,
    config: ConfigOption = None,
    out: OutOption = DEFAULT_OUT,
    format: FormatOption = None,
    frames: FramesOption = None, jump: JumpOption = 0,
) -> None:
    """Radar odometry (points -> KISS-ICP with a polar yaw prior) over a sequence, scored against GPS.

    Writes poses (TUM, KITTI), the GPS reference in the same frames, tracks (GeoJSON, GPX), metrics.json,
    the effective config, report.html and plots into <out>/<sequence>/odometry/<time>/ (plus a 'latest'
    link). Ctrl-C (or SIGTERM, SIGHUP) stops after the current frame and writes the trajectory so far
    (metrics.json: interrupted).

    Example: xpress-slam odometry data/single_island --out results
    """
    stop = StopFlag()
    run = runs.odometry(dataset_dir, load_config(config, frame_overrides(frames, jump)), out, format, jump,
                        cli_monitor(stop))
    for note in run.notes:
        say(console, "note:", note, style="yellow")
    console.print(_odometry_table(run.sequence_name, run.result, run.metrics, run.truth_metrics))
    say(console, "results in", run.run_dir, style="bold")
    if run.result.interrupted or stop():
        raise stop.interrupted(f"{run.result.n_frames} of {run.sequence_frames} frames done, results in "
                               f"{run.run_dir}")


def _odometry_table(name: str, result: OdometryResult, metrics, gt_metrics) -> Table:
    """Counts, median timings and the metrics against GPS and truth; one value per cell."""
    table = Table(title=f"odometry: {name}", show_header=True, header_style="bold")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    s = result.summary()
    table.add_row("frames", str(s["n_frames"]))
    table.add_row("frames degenerate (too few points, refused)", str(s["n_degenerate"]))
    table.add_row("frames skipped (unreadable)", str(s["n_skipped"]))
    table.add_row("points per frame (mean)", f"{s['mean_points']:.0f}")
    for key, what in (("points", "points"), ("priors", "image priors"), ("registration", "registration"),
                      ("total", "total")):
        table.add_row(f"ms per frame, median: {what}", fmt(s.get(f"median_{key}_ms"), 1))
    if metrics is not None:
        _metrics_rows(table, "GPS", metrics)
    if gt_metrics is not None:
        _metrics_rows(table, "truth", gt_metrics)
    return table


@app.command("evaluate")
def evaluate_cmd(
    est_tum: Path = typer.Argument(..., help="Estimated trajectory, TUM format (any tool's)."),
    gps: Path = typer.Option(..., "--gps", help="Sequence folder whose GPS is the reference."),
    align: str = typer.Option("umeyama", "--align", help="Headline alignment: umeyama | first."),
    config: ConfigOption = None,
    format: FormatOption = None,
    json_out: Optional[Path] = typer.Option(None, "--json", help="Also write the metrics to this JSON file."),
) -> None:
    """ATE (Umeyama and first-pose alignment) and KITTI-style drift of a TUM trajectory against a sequence's GPS.

    Example: xpress-slam evaluate results/single_island/odometry/latest/odometry.tum --gps data/single_island
    """
    if align not in ("umeyama", "first"):
        raise typer.BadParameter("--align must be 'umeyama' or 'first'")
    cfg = load_config(config, {"evaluation": {"alignment": align}})
    est = read_tum(est_tum)
    seq = open_sequence(gps, cfg.dataset, format)
    if seq.gps is None or len(seq.gps) < 2:
        raise DataError("the sequence has no GPS (gt_pose.csv) to evaluate against", gps)
    origin = default_origin(seq.gps, seq.geodetic_origin)
    try:
        m = evaluate_trajectory(est, seq.gps, origin, cfg.evaluation)
    except EvaluationError as exc:
        raise DataError(str(exc), est_tum) from None
    table = Table(title=f"{est_tum.name} against the GPS of {seq.name}", header_style="bold")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    _metrics_rows(table, "GPS", m)
    console.print(table)
    if json_out is not None:
        write_json(json_out, {"estimate": str(est_tum), "sequence": seq.name, "geodetic_origin": list(origin),
                              "evaluation": {"gps": m.to_dict()}})
        console.print(f"wrote {json_out}")
