"""``xpress-slam pr-eval``: the XPRESS paper's place-recognition evaluation of one or two sequences."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator, Optional

import numpy as np
import typer
from rich.table import Table

from ..config import XpressSlamConfig, load_config, save_config
from ..datasets.filtered import with_clutter_filter
from ..errors import ConfigError, DataError, XpressSlamError
from ..executor import Task
from ..evaluation.trajectory import default_origin, gps_at_stamps
from ..io.pr_results import SWEEP_COLUMNS, TABLE_COLUMNS, write_curves, write_queries
from ..io.report import fmt, write_pr_report
from ..io.results import write_json
from ..io.run_folder import RunFolder
from ..io.tables import markdown_table, write_table
from ..multisession.config import inter_session_place_recognition
from ..place_recognition import DISPLAY_NAMES, METHODS, make_place_recognizer
from ..place_recognition.base import PlaceRecognizer
from ..place_recognition.experiment import (SWEEP_GRID, PrExperiment, evaluate, run_inter_session,
                                            run_intra_session, summary_rows, sweep_rows, sweep_variants)
from ..place_recognition.xpress import XpressRecognizer
from .app import app, console, frame_overrides, open_window, progress_bar, run_tasks, say
from .options import (DEFAULT_OUT, ConfigOption, FormatOption, FramesOption, JumpOption, OutOption,
                      SchedulerOption, TaskMemoryOption, WorkersOption)
from .slam import make_executor

DEFAULT_METHODS = "xpress,ringkey,referee,radvlad,fft-radvlad"


def _positions(seq, origin, max_gap_s: float) -> np.ndarray:
    if seq.gps is None or len(seq.gps) < 2:
        raise DataError("the sequence has no GPS track: place recognition is scored against GPS",
                        getattr(seq, "root", seq.name))
    xy, _ = gps_at_stamps(seq.gps, origin, seq.stamps_ns, max_gap_s)
    if not np.isfinite(xy).all(axis=1).any():
        raise DataError("no radar frame has a GPS position", getattr(seq, "root", seq.name))
    return xy


@contextmanager
def _no_progress(description: str, total: int | None) -> Iterator[Callable[[int], None]]:
    yield lambda n=1: None


def run_experiment(dataset: Path, db: Path | None, cfg: XpressSlamConfig, format: str | None,
                   recs: dict[str, PlaceRecognizer], max_frames: int | None,
                   progress=_no_progress, jump: int = 0) -> PrExperiment:
    """Open the query (and database) sequence from frame ``jump`` and run the recognizers over it, intra- or inter-session."""
    pr_cfg = cfg.place_recognition
    ev = cfg.evaluation.place_recognition
    gap_s = float(getattr(cfg.evaluation, "max_gps_gap_s", 5.0))
    # through the shared clutter front-end when cfg.clutter_filter.enabled (the sweep's tasks too)
    query_seq = with_clutter_filter(open_window(dataset, cfg.dataset, format, jump), cfg.clutter_filter)
    stride = pr_cfg.radvlad.vocabulary_stride
    if db is None:
        origin = default_origin(query_seq.gps, query_seq.geodetic_origin) if query_seq.gps is not None else None
        xy = _positions(query_seq, origin, gap_s)
        n = len(query_seq) if max_frames is None else min(max_frames, len(query_seq))
        total = n + (len(range(0, n, stride)) if any(r.needs_fit for r in recs.values()) else 0)
        with progress(f"pr-eval {query_seq.name}", total) as advance:
            return run_intra_session(query_seq, recs, xy, ev, stride, advance, n_frames=n)
    db_seq = with_clutter_filter(open_window(db, cfg.dataset, format, jump), cfg.clutter_filter)
    if db_seq.gps is None:
        raise DataError("the database sequence has no GPS track", db)
    origin = default_origin(db_seq.gps, db_seq.geodetic_origin)  # one metric frame for both
    db_xy, q_xy = _positions(db_seq, origin, gap_s), _positions(query_seq, origin, gap_s)
    n_db = len(db_seq) if max_frames is None else min(max_frames, len(db_seq))
    n_q = len(query_seq) if max_frames is None else min(max_frames, len(query_seq))
    total = n_db + len(range(0, n_q, ev.query_stride)) + (
        len(range(0, n_db, stride)) if any(r.needs_fit for r in recs.values()) else 0)
    with progress(f"pr-eval {query_seq.name} vs {db_seq.name}", total) as advance:
        return run_inter_session(db_seq, query_seq, recs, db_xy, q_xy, ev, stride, advance, n_frames=max_frames)


def pr_task(dataset: Path, db: Path | None, cfg: XpressSlamConfig, format: str | None, methods: list[str],
            parameter: str | None, max_frames: int | None, jump: int = 0) -> PrExperiment:
    """One task of ``pr-eval --sweep``: the listed methods (``parameter`` None) or the XPRESS variants of
    one swept parameter; returns the experiment (every query's top-1 answer, no images)."""
    pr_cfg = cfg.place_recognition if db is None else inter_session_place_recognition(cfg)
    if parameter is None:
        recs = {m: make_place_recognizer(m, pr_cfg) for m in methods}
    else:
        recs = dict(sweep_variants(pr_cfg, cfg.experiment.pr_sweep, parameter))
    return run_experiment(dataset, db, cfg, format, recs, max_frames, jump=jump)


def _sweep_experiment(dataset: Path, db: Path | None, cfg: XpressSlamConfig, format: str | None,
                      methods: list[str], max_frames: int | None, executor, jump: int = 0) -> PrExperiment:
    """The methods and the ablation variants as tasks on the executor, merged into one experiment."""
    sweep = cfg.experiment.pr_sweep
    groups: list[str | None] = [None] + [name for name, _, values in SWEEP_GRID if getattr(sweep, values)]
    where = dataset.name if db is None else f"{dataset.name} vs {db.name}"
    tasks = [Task(group or "methods", pr_task, (dataset.resolve(), db.resolve() if db is not None else None, cfg,
                                                format, methods, group, max_frames, jump),
                  {"sequence": where, "setting": group or "methods"}) for group in groups]
    outcomes = run_tasks(executor, tasks, f"pr-eval --sweep {where}")
    if executor.interrupted:
        raise typer.Exit(130)
    if not outcomes[0].ok:
        raise XpressSlamError(outcomes[0].error)
    exp = outcomes[0].value
    for o in outcomes[1:]:
        if o.ok:
            exp.runs.update(o.value.runs)
            exp.skipped_frames = max(exp.skipped_frames, o.value.skipped_frames)
    return exp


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
    figure_frame: Optional[int] = typer.Option(None, "--figure-frame", help="Write the Fig. 4-like plot of this frame."),
    frames: FramesOption = None, jump: JumpOption = 0,
    radius: Optional[float] = typer.Option(None, "--radius", help="Revisit radius in metres (default: config, 100)."),
    workers: WorkersOption = None, scheduler: SchedulerOption = None, task_memory: TaskMemoryOption = None,
) -> None:
    """Place recognition as in the XPRESS paper: top-1 per query (every 5th frame), PR/ROC AUC, F1, Recall@1.

    Writes report.html, results.md/.csv/.json (paper Tables I/II), pr_curve.png, roc_curve.png, curves.json,
    queries_<method>.csv and config.yaml into <out>/<sequence>/pr-eval/<time>/; --sweep adds
    sweep.md/.csv/.json (Table III). A metric that is undefined on the queries (ROC-AUC when every query
    has a revisit) shows as n/a. With --sweep the listed methods and each swept parameter's
    XPRESS variants are separate tasks, run in parallel as in `batch` (--workers, --scheduler). Examples:

      xpress-slam pr-eval data/single_island --out results

      xpress-slam pr-eval data/single_island --db data/island_expedition --methods xpress,ringkey
    """
    names = _method_names(methods)
    overrides = frame_overrides(frames, jump)
    if radius is not None:
        overrides = {**(overrides or {}), "evaluation": {"place_recognition": {"revisit_radius_m": radius}}}
    cfg = load_config(config, overrides)
    query_seq = with_clutter_filter(open_window(dataset, cfg.dataset, format, jump), cfg.clutter_filter)  # --figure-frame
    if figure_frame is not None and not 0 <= figure_frame < len(query_seq):
        raise ConfigError(f"--figure-frame {figure_frame} is outside 0..{len(query_seq) - 1}")
    run_name = query_seq.name if db is None else f"{query_seq.name}__vs__{open_window(db, cfg.dataset, format, jump).name}"
    folder = RunFolder.create(out, run_name, "pr-eval")  # checked for writing before any computation
    try:
        if sweep:
            exp = _sweep_experiment(dataset, db, cfg, format, names, frames,
                                    make_executor(workers, scheduler, task_memory), jump)
        else:
            pr_cfg = cfg.place_recognition if db is None else inter_session_place_recognition(cfg)
            recs = {m: make_place_recognizer(m, pr_cfg) for m in names}
            exp = run_experiment(dataset, db, cfg, format, recs, frames, progress_bar, jump)
        run_dir, title, rows, srows = _write_pr_run(folder, exp, names, cfg, sweep, query_seq, figure_frame)
    except BaseException:
        folder.abandon()
        raise
    console.print(_results_table(title, rows))
    if rows:
        console.print(f"queries: {rows[0]['n_queries']}, with a revisit: {rows[0]['n_with_revisit']}, "
                      f"skipped frames: {exp.skipped_frames}")
    if sweep:
        console.print(markdown_table(srows, SWEEP_COLUMNS), markup=False, highlight=False)
    say(console, "results in", f"{run_dir} (open report.html)", style="bold")


def _method_names(methods: str) -> list[str]:
    """The --methods list, checked against the known methods."""
    names = [m.strip().lower() for m in methods.split(",") if m.strip()]
    bad = [m for m in names if m not in METHODS]
    if bad or not names:
        raise ConfigError(f"unknown method(s) {', '.join(bad) or '(none)'}; known: {', '.join(METHODS)}")
    return names


def _write_pr_run(folder: RunFolder, exp: PrExperiment, names: list[str], cfg: XpressSlamConfig, sweep: bool,
                  query_seq, figure_frame: int | None) -> tuple[Path, str, list[dict], list[dict]]:
    """The run folder's tables, curves, plots, summary and report; returns (run folder, title, rows,
    sweep rows)."""
    ev = cfg.evaluation.place_recognition
    results = evaluate(exp, ev.revisit_radius_m)
    main = {k: v for k, v in results.items() if k in names}
    rows = summary_rows(exp, main, ev.revisit_radius_m)
    run_dir = folder.staging
    save_config(cfg, run_dir / "config.yaml")
    kind = "intra-session" if exp.kind == "intra" else "inter-session"
    title = f"{kind} place recognition: {exp.query_name}" + (
        f" against {exp.database_name}" if exp.kind == "inter" else "") + f" (revisit radius {ev.revisit_radius_m:g} m)"
    write_table(run_dir / "results", rows, TABLE_COLUMNS, title=title)
    for run in exp.runs.values():
        write_queries(run_dir, run, exp.query_xy, exp.database_xy)
    write_curves(run_dir, {k: c for k, (_, c) in results.items()})
    _plot_pr_run(run_dir, exp, main, cfg, query_seq, figure_frame)
    srows = sweep_rows(exp, cfg.experiment.pr_sweep, ev.revisit_radius_m) if sweep else []
    if sweep:
        write_table(run_dir / "sweep", srows, SWEEP_COLUMNS, title=f"ablation: {exp.query_name}")
    write_json(run_dir / "summary.json", {"kind": exp.kind, "query": exp.query_name, "database": exp.database_name,
                                          "skipped_frames": exp.skipped_frames, "rows": rows})
    write_pr_report(run_dir, title, rows, cfg, srows)
    return folder.commit(), title, rows, srows


def _plot_pr_run(run_dir: Path, exp: PrExperiment, main: dict, cfg: XpressSlamConfig, query_seq,
                 figure_frame: int | None) -> None:
    """pr_curve.png, roc_curve.png and, with --figure-frame, the XPRESS figure of that frame."""
    from ..plotting.place_recognition import plot_pr_curves, plot_roc_curves, plot_xpress_frame

    curves = {DISPLAY_NAMES.get(k, k): c for k, (_, c) in main.items()}
    metrics = {DISPLAY_NAMES.get(k, k): m for k, (m, _) in main.items()}
    plot_pr_curves(run_dir / "pr_curve.png", curves, metrics, title=f"{exp.query_name}: precision-recall")
    plot_roc_curves(run_dir / "roc_curve.png", curves, metrics, title=f"{exp.query_name}: ROC")
    if figure_frame is not None:
        xp = XpressRecognizer(cfg.place_recognition)
        frame = query_seq[figure_frame]
        plot_xpress_frame(run_dir / f"xpress_frame_{figure_frame}.png", frame.image, xp.describe(frame),
                          exp.cluster_counts, figure_frame, title=f"{exp.query_name} frame {figure_frame}")


def _results_table(title: str, rows: list[dict]) -> Table:
    table = Table(title=title, show_header=True, header_style="bold")
    for col in ("Method", "Time (ms)", "AUC", "F1", "ROC", "Recall@1", "Describe (ms)"):
        table.add_column(col, justify="left" if col == "Method" else "right")
    for r in rows:
        table.add_row(r["method"], fmt(r["time_ms"]), fmt(r["auc"]), fmt(r["f1"]), fmt(r["roc"]),
                      fmt(r["recall_at_1"]), fmt(r["describe_ms"]))
    return table
