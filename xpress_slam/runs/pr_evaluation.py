"""``pr_eval``: place recognition as in the XPRESS paper on one sequence (intra-session) or a query
sequence against a database sequence (inter-session), scored against GPS, written to a run folder."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np

from ..config import XpressSlamConfig, save_config
from ..config_base import read_yaml_mapping
from ..datasets.filtered import with_clutter_filter
from pydantic import ValidationError

from ..errors import ConfigError, DataError, XpressSlamError
from ..evaluation.trajectory import MAX_GPS_GAP_S, default_origin, gps_at_stamps
from ..executor import Executor, Task
from ..io.pr_results import SWEEP_COLUMNS, TABLE_COLUMNS, write_curves, write_queries
from ..io.report import write_pr_report
from ..io.run_folder import RunFolder
from ..io.tables import write_json, write_table
from ..multisession.config import inter_session_place_recognition
from ..place_recognition import DISPLAY_NAMES, METHODS, make_place_recognizer
from ..place_recognition.base import PlaceRecognizer
from ..place_recognition.radvlad import VOCABULARY_STRIDE
from ..place_recognition.experiment import (QUERY_STRIDE, SWEEP_GRID, PrExperiment, PrSweepConfig, evaluate, run_inter_session,
                                            run_intra_session, summary_rows, sweep_rows, sweep_variants)
from ..place_recognition.xpress import XpressRecognizer
from ..types import Sequence
from .base import QUIET, ConfigLike, Monitor, as_config, open_window
from .single import DEFAULT_OUT
from .tasks import make_executor

DEFAULT_METHODS = ("xpress", "ringkey", "referee", "radvlad", "fft-radvlad")
"""The methods compared when none are named: XPRESS and the paper's baselines."""


@dataclass
class PrEvalRun:
    """A place-recognition evaluation: the experiment (every query's answers), the table's title and
    rows (paper Tables I/II), the ablation rows (Table III, with ``sweep``) and the run folder."""

    experiment: PrExperiment
    title: str
    rows: list[dict]
    run_dir: Path
    sweep_rows: list[dict] = field(default_factory=list)


def pr_eval(dataset: str | Path, db: str | Path | None = None, methods: Iterable[str] | str = DEFAULT_METHODS,
            config: ConfigLike = None, out: str | Path = DEFAULT_OUT, format: str | None = None,
            sweep: PrSweepConfig | None = None, figure_frame: int | None = None, frames: int | None = None, jump: int = 0,
            executor: Executor | None = None, monitor: Monitor = QUIET) -> PrEvalRun:
    """Top-1 per query, PR/ROC AUC, F1 and Recall@1 of ``methods`` on ``dataset`` (against ``db`` if
    given), from frame ``jump``, ``frames`` of them (None: all); ``sweep`` adds its ablation grid
    (``PrSweepConfig()``: paper Table III; ``load_pr_sweep``: a grid file) as tasks on ``executor``;
    ``figure_frame`` adds the XPRESS figure of that frame.
    Writes report.html, results.md/.csv/.json, the curves, queries_<method>.csv and config.yaml into
    ``out/<sequence>/pr-eval/<time>/``."""
    names = method_names(methods)
    dataset, db, cfg = Path(dataset), Path(db) if db is not None else None, as_config(config)
    query_seq = with_clutter_filter(open_window(dataset, cfg.dataset, format, jump), cfg.clutter_filter)
    if figure_frame is not None and not 0 <= figure_frame < len(query_seq):
        raise ConfigError(f"--figure-frame {figure_frame} is outside 0..{len(query_seq) - 1}")
    run_name = query_seq.name if db is None else f"{query_seq.name}__vs__{open_window(db, cfg.dataset, format, jump).name}"
    folder = RunFolder.create(out, run_name, "pr-eval")  # checked for writing before any computation
    try:
        if sweep is not None:
            exp = _sweep_experiment(dataset, db, cfg, sweep, format, names, frames, executor or make_executor(),
                                    jump, monitor)
        else:
            pr_cfg = cfg.place_recognition if db is None else inter_session_place_recognition(cfg)
            recs = {m: make_place_recognizer(m, pr_cfg) for m in names}
            exp = run_experiment(dataset, db, cfg, format, recs, frames, monitor, jump)
        return _write_pr_run(folder, exp, names, cfg, sweep, query_seq, figure_frame)
    except BaseException:
        folder.abandon()
        raise


def load_pr_sweep(path: str | Path) -> PrSweepConfig:
    """The ablation grid of a YAML file (``PrSweepConfig``'s fields; those not named keep the paper's
    values); ConfigError naming the file and line when a field is unknown or a value invalid."""
    source = read_yaml_mapping(path, expected="a mapping of PrSweepConfig fields")
    try:
        return PrSweepConfig.model_validate(source.data)
    except ValidationError as err:
        first = err.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise ConfigError(f"invalid ablation grid: {where}: {first['msg']}", path, source.line(first["loc"])) from None


def method_names(methods: Iterable[str] | str) -> list[str]:
    """The methods (a list or a comma-separated string), checked against the known methods."""
    if isinstance(methods, str):
        methods = methods.split(",")
    names = [m.strip().lower() for m in methods if m.strip()]
    bad = [m for m in names if m not in METHODS]
    if bad or not names:
        raise ConfigError(f"unknown method(s) {', '.join(bad) or '(none)'}; known: {', '.join(METHODS)}")
    return names


def _positions(seq: Sequence, origin, max_gap_s: float) -> np.ndarray:
    if seq.gps is None or len(seq.gps) < 2:
        raise DataError("the sequence has no GPS track: place recognition is scored against GPS",
                        getattr(seq, "root", seq.name))
    xy, _ = gps_at_stamps(seq.gps, origin, seq.stamps_ns, max_gap_s)
    if not np.isfinite(xy).all(axis=1).any():
        raise DataError("no radar frame has a GPS position", getattr(seq, "root", seq.name))
    return xy


def run_experiment(dataset: Path, db: Path | None, cfg: XpressSlamConfig, format: str | None,
                   recs: dict[str, PlaceRecognizer], max_frames: int | None,
                   monitor: Monitor = QUIET, jump: int = 0) -> PrExperiment:
    """Open the query (and database) sequence from frame ``jump`` and run the recognizers over it, intra- or inter-session."""
    ev = cfg.evaluation.place_recognition
    gap_s = MAX_GPS_GAP_S
    # through the shared clutter front-end when cfg.clutter_filter.enabled (the sweep's tasks too)
    query_seq = with_clutter_filter(open_window(dataset, cfg.dataset, format, jump), cfg.clutter_filter)
    stride = VOCABULARY_STRIDE
    if db is None:
        origin = default_origin(query_seq.gps, query_seq.geodetic_origin) if query_seq.gps is not None else None
        xy = _positions(query_seq, origin, gap_s)
        n = len(query_seq) if max_frames is None else min(max_frames, len(query_seq))
        total = n + (len(range(0, n, stride)) if any(r.needs_fit for r in recs.values()) else 0)
        with monitor.progress(f"pr-eval {query_seq.name}", total) as advance:
            return run_intra_session(query_seq, recs, xy, ev, stride, advance, n_frames=n)
    db_seq = with_clutter_filter(open_window(db, cfg.dataset, format, jump), cfg.clutter_filter)
    if db_seq.gps is None:
        raise DataError("the database sequence has no GPS track", db)
    origin = default_origin(db_seq.gps, db_seq.geodetic_origin)  # one metric frame for both
    db_xy, q_xy = _positions(db_seq, origin, gap_s), _positions(query_seq, origin, gap_s)
    n_db = len(db_seq) if max_frames is None else min(max_frames, len(db_seq))
    n_q = len(query_seq) if max_frames is None else min(max_frames, len(query_seq))
    total = n_db + len(range(0, n_q, QUERY_STRIDE)) + (
        len(range(0, n_db, stride)) if any(r.needs_fit for r in recs.values()) else 0)
    with monitor.progress(f"pr-eval {query_seq.name} vs {db_seq.name}", total) as advance:
        return run_inter_session(db_seq, query_seq, recs, db_xy, q_xy, ev, stride, advance, n_frames=max_frames)


def pr_task(dataset: Path, db: Path | None, cfg: XpressSlamConfig, format: str | None, methods: list[str],
            parameter: str | None, max_frames: int | None, jump: int = 0,
            sweep: PrSweepConfig | None = None) -> PrExperiment:
    """One task of the ablation sweep: the listed methods (``parameter`` None) or the XPRESS variants of
    one swept parameter; returns the experiment (every query's top-1 answer, no images)."""
    pr_cfg = cfg.place_recognition if db is None else inter_session_place_recognition(cfg)
    if parameter is None:
        recs = {m: make_place_recognizer(m, pr_cfg) for m in methods}
    else:
        recs = dict(sweep_variants(pr_cfg, sweep or PrSweepConfig(), parameter))
    return run_experiment(dataset, db, cfg, format, recs, max_frames, jump=jump)


def _sweep_experiment(dataset: Path, db: Path | None, cfg: XpressSlamConfig, sweep: PrSweepConfig,
                      format: str | None, methods: list[str], max_frames: int | None, executor: Executor, jump: int,
                      monitor: Monitor) -> PrExperiment:
    """The methods and the ablation variants as tasks on the executor, merged into one experiment."""
    groups: list[str | None] = [None] + [name for name, _, values in SWEEP_GRID if getattr(sweep, values)]
    where = dataset.name if db is None else f"{dataset.name} vs {db.name}"
    tasks = [Task(group or "methods", pr_task, (dataset.resolve(), db.resolve() if db is not None else None, cfg,
                                                format, methods, group, max_frames, jump, sweep),
                  {"sequence": where, "setting": group or "methods"}) for group in groups]
    outcomes = monitor.run_tasks(executor, tasks, f"pr-eval --sweep {where}")
    if executor.interrupted:
        raise KeyboardInterrupt("pr-eval --sweep: the unfinished tasks were cancelled")
    if not outcomes[0].ok:
        raise XpressSlamError(outcomes[0].error)
    exp = outcomes[0].value
    for o in outcomes[1:]:
        if o.ok:
            exp.runs.update(o.value.runs)
            exp.skipped_frames = max(exp.skipped_frames, o.value.skipped_frames)
    return exp


def _write_pr_run(folder: RunFolder, exp: PrExperiment, names: list[str], cfg: XpressSlamConfig,
                  sweep: PrSweepConfig | None,
                  query_seq: Sequence, figure_frame: int | None) -> PrEvalRun:
    """The run folder's tables, curves, plots, summary and report."""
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
    srows = sweep_rows(exp, sweep, ev.revisit_radius_m) if sweep is not None else []
    if sweep is not None:
        save_config(sweep, run_dir / "sweep_grid.yaml")
        write_table(run_dir / "sweep", srows, SWEEP_COLUMNS, title=f"ablation: {exp.query_name}")
    write_json(run_dir / "summary.json", {"kind": exp.kind, "query": exp.query_name, "database": exp.database_name,
                                          "skipped_frames": exp.skipped_frames, "rows": rows})
    write_pr_report(run_dir, title, rows, cfg, srows)
    return PrEvalRun(exp, title, rows, folder.commit(), srows)


def _plot_pr_run(run_dir: Path, exp: PrExperiment, main: dict, cfg: XpressSlamConfig, query_seq: Sequence,
                 figure_frame: int | None) -> None:
    """pr_curve.png, roc_curve.png and, with ``figure_frame``, the XPRESS figure of that frame."""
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
