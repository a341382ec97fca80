"""``xpress-slam pr-eval``: the XPRESS paper's place-recognition evaluation of one or two sequences."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from .. import runs
from ..config import load_config
from ..io.pr_results import SWEEP_COLUMNS
from ..io.report import fmt
from ..io.tables import markdown_table
from ..place_recognition import METHODS
from .app import app, cli_monitor, console, frame_overrides, say
from .options import (DEFAULT_OUT, ConfigOption, FormatOption, FramesOption, JumpOption, OutOption,
                      SchedulerOption, TaskMemoryOption, WorkersOption)

DEFAULT_METHODS = ",".join(runs.DEFAULT_METHODS)


@app.command("pr-eval")
def pr_eval_cmd(
    dataset: Path = typer.Argument(..., help="Query sequence folder (intra-session: also the database)."),
    db: Optional[Path] = typer.Option(None, "--db", help="Database sequence: inter-session evaluation (XPRESS "
                                      "queries as multi-session ones: multi_session.shifted_queries)."),
    methods: str = typer.Option(DEFAULT_METHODS, "--methods", "-m",
                                help=f"Comma-separated, from: {', '.join(METHODS)}."),
    out: OutOption = DEFAULT_OUT,
    config: ConfigOption = None,
    format: FormatOption = None,
    sweep: bool = typer.Option(False, "--sweep", help="Also run the ablation grid (paper Table III)."),
    sweep_grid: Optional[Path] = typer.Option(None, "--sweep-grid", help="YAML file of the ablation grid's value "
                                              "lists (implies --sweep; e.g. configs/pr_sensitivity.yaml)."),
    figure_frame: Optional[int] = typer.Option(None, "--figure-frame", help="Write the Fig. 4-like plot of this frame."),
    frames: FramesOption = None, jump: JumpOption = 0,
    radius: Optional[float] = typer.Option(None, "--radius", help="Revisit radius in metres (default: config, 100)."),
    workers: WorkersOption = None, scheduler: SchedulerOption = None, task_memory: TaskMemoryOption = None,
) -> None:
    """Place recognition as in the XPRESS paper: top-1 per query (every 5th frame), PR/ROC AUC, F1, Recall@1.

    Writes report.html, results.md/.csv/.json (paper Tables I/II), pr_curve.png, roc_curve.png, curves.json,
    queries_<method>.csv and config.yaml into <out>/<sequence>/pr-eval/<time>/; --sweep adds
    sweep.md/.csv/.json (Table III) and its grid, sweep_grid.yaml. A metric that is undefined on the queries (ROC-AUC when every query
    has a revisit) shows as n/a. With --sweep the listed methods and each swept parameter's
    XPRESS variants are separate tasks, run in parallel as in `batch` (--workers, --scheduler). Examples:

      xpress-slam pr-eval data/single_island --out results

      xpress-slam pr-eval data/single_island --db data/island_expedition --methods xpress,ringkey
    """
    overrides = frame_overrides(frames, jump)
    if radius is not None:
        overrides = {**(overrides or {}), "evaluation": {"place_recognition": {"revisit_radius_m": radius}}}
    names = runs.pr_evaluation.method_names(methods)
    cfg = load_config(config, overrides)
    grid = runs.pr_evaluation.load_pr_sweep(sweep_grid) if sweep_grid is not None else (
        runs.pr_evaluation.PrSweepConfig() if sweep else None)
    executor = runs.make_executor(workers, scheduler, task_memory) if grid is not None else None
    run = runs.pr_eval(dataset, db, names, cfg, out, format, grid, figure_frame, frames, jump, executor, cli_monitor())
    console.print(_results_table(run.title, run.rows))
    if run.rows:
        console.print(f"queries: {run.rows[0]['n_queries']}, with a revisit: {run.rows[0]['n_with_revisit']}, "
                      f"skipped frames: {run.experiment.skipped_frames}")
    if grid is not None:
        console.print(markdown_table(run.sweep_rows, SWEEP_COLUMNS), markup=False, highlight=False)
    say(console, "results in", f"{run.run_dir} (open report.html)", style="bold")


def _results_table(title: str, rows: list[dict]) -> Table:
    table = Table(title=title, show_header=True, header_style="bold")
    for col in ("Method", "Time (ms)", "AUC", "F1", "ROC", "Recall@1", "Describe (ms)"):
        table.add_column(col, justify="left" if col == "Method" else "right")
    for r in rows:
        table.add_row(r["method"], fmt(r["time_ms"]), fmt(r["auc"]), fmt(r["f1"]), fmt(r["roc"]),
                      fmt(r["recall_at_1"]), fmt(r["describe_ms"]))
    return table
