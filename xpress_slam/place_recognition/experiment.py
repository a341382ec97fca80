"""The paper's place-recognition experiment: run methods over sequences, then score them. No file I/O.

``run_intra_session``: every frame is described and added in order; every ``QUERY_STRIDE``-th frame
first queries the database restricted to ids <= index - ``exclude_recent_frames``.
``run_inter_session``: the whole database sequence is added, then every ``QUERY_STRIDE``-th frame of
the query sequence queries all of it. Methods that need a vocabulary (RadVLAD) are fitted on every
``vocabulary_stride``-th frame of the database sequence first. ``evaluate`` turns a run plus the GPS
positions into the paper's metrics for any revisit radius (the radius does not change the runs).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Literal

import numpy as np
from pydantic import Field

from ..config_base import Section
from ..evaluation.config import PrEvaluationConfig
from ..evaluation.place_recognition import PrCurves, PrMetrics, match_is_correct, pr_metrics, revisit_ground_truth
from ..frames import readable_frames
from ..types import Sequence
from .base import PlaceRecognizer
from .config import PlaceRecognitionConfig
from .xpress import XpressDescriptor, XpressRecognizer

QUERY_STRIDE = 5
"""Queries are every n-th frame of the query sequence (the paper's protocol, IV-B)."""
EXCLUDE_RECENT_S = 0.0
"""Intra-session: database frames less than this many seconds older than the query are excluded too
(0 = off; ``evaluation.place_recognition.exclude_recent_frames`` is the paper's window)."""

log = logging.getLogger(__name__)


@dataclass
class MethodRun:
    """The top-1 answer of one method (variant) to every query."""

    method: str
    query_index: np.ndarray
    """Frame index of each query in the query sequence."""
    match_index: np.ndarray
    """Frame index of the top-1 match in the database sequence, -1 when there was none."""
    scores: np.ndarray
    """Top-1 score, NaN when there was no match."""
    yaw_rad: np.ndarray
    """Relative yaw of the top-1 match where the method gives one, else NaN."""
    max_db_index: np.ndarray | None
    """Intra-session: the largest database index each query could match; None = all (inter-session)."""
    describe_ms: float = float("nan")
    query_ms: float = float("nan")
    n_database: int = 0


@dataclass
class PrExperiment:
    kind: str
    """"intra" or "inter"."""
    query_name: str
    database_name: str
    query_xy: np.ndarray
    database_xy: np.ndarray
    runs: dict[str, MethodRun] = field(default_factory=dict)
    cluster_counts: np.ndarray | None = None
    """XPRESS cluster count of every query-sequence frame (for the Fig. 4-like plot); -1 = unread."""
    skipped_frames: int = 0


def _describe_key(rec: PlaceRecognizer) -> object:
    """Recognizers with the same key produce the same descriptor (XPRESS variants that differ only in p
    or in how they query)."""
    if isinstance(rec, XpressRecognizer):
        return ("xpress", tuple(sorted(rec.config.model_dump(
            exclude={"cluster_count_tolerance", "cluster_count_relative", "cluster_count_fallback",
                     "query_shifts"}).items())))
    return id(rec)


class _Describer:
    """Describes one frame once per distinct descriptor and accumulates the time it took."""

    def __init__(self, recognizers: dict[str, PlaceRecognizer]):
        self.recognizers = recognizers
        self.keys = {name: _describe_key(r) for name, r in recognizers.items()}
        self.time_s = {k: 0.0 for k in self.keys.values()}
        self.count = {k: 0 for k in self.keys.values()}

    def __call__(self, frame) -> dict[str, object]:
        cache: dict[object, object] = {}
        out = {}
        for name, rec in self.recognizers.items():
            key = self.keys[name]
            if key not in cache:
                t0 = time.perf_counter()
                cache[key] = rec.describe(frame)
                self.time_s[key] += time.perf_counter() - t0
                self.count[key] += 1
            out[name] = cache[key]
        return out

    def mean_ms(self, name: str) -> float:
        key = self.keys[name]
        return 1e3 * self.time_s[key] / self.count[key] if self.count[key] else float("nan")


def _fit_all(recognizers: dict[str, PlaceRecognizer], db: Sequence, stride: int,
             advance: Callable[[int], None] | None) -> None:
    need = {n: r for n, r in recognizers.items() if r.needs_fit}
    if not need:
        return
    train: dict[str, list] = {n: [] for n in need}
    for _, frame in readable_frames(db, range(0, len(db), stride)):
        for n, r in need.items():
            train[n].append(r.describe(frame))
        if advance:
            advance(1)
    for n, r in need.items():
        log.info("fitting the %s vocabulary on %d frames", n, len(train[n]))
        r.fit(train[n])


def _empty_runs(recognizers: dict[str, PlaceRecognizer], n: int, intra: bool) -> dict[str, dict[str, list]]:
    return {name: {"q": [], "m": [], "s": [], "y": [], "max": [], "t": []} for name in recognizers}


def _record(acc: dict[str, list], q: int, matches, max_id: int | None, dt: float) -> None:
    acc["q"].append(q)
    acc["max"].append(-1 if max_id is None else max_id)
    acc["t"].append(dt)
    if matches:
        m = matches[0]
        acc["m"].append(m.frame_id)
        acc["s"].append(m.score)
        acc["y"].append(np.nan if m.yaw_rad is None else m.yaw_rad)
    else:
        acc["m"].append(-1)
        acc["s"].append(np.nan)
        acc["y"].append(np.nan)


def _finish(exp: PrExperiment, recognizers, accs, describer: _Describer, intra: bool) -> PrExperiment:
    for name, acc in accs.items():
        exp.runs[name] = MethodRun(
            method=name, query_index=np.asarray(acc["q"], np.int64), match_index=np.asarray(acc["m"], np.int64),
            scores=np.asarray(acc["s"], float), yaw_rad=np.asarray(acc["y"], float),
            max_db_index=np.asarray(acc["max"], np.int64) if intra else None,
            describe_ms=describer.mean_ms(name),
            query_ms=1e3 * float(np.mean(acc["t"])) if acc["t"] else float("nan"),
            n_database=len(recognizers[name]))
    return exp


def recent_window_max_id(stamps_ns: np.ndarray, i: int, exclude_frames: int, exclude_s: float) -> int:
    """The newest database frame query i may match: at least exclude_frames and exclude_s older."""
    max_id = i - exclude_frames
    if exclude_s > 0:
        limit = int(stamps_ns[i]) - int(round(exclude_s * 1e9))
        max_id = min(max_id, int(np.searchsorted(stamps_ns, limit, side="right")) - 1)
    return max_id


def run_intra_session(sequence: Sequence, recognizers: dict[str, PlaceRecognizer], xy: np.ndarray,
                      cfg: PrEvaluationConfig | None = None, vocabulary_stride: int = 5,
                      advance: Callable[[int], None] | None = None, n_frames: int | None = None) -> PrExperiment:
    """Queries every QUERY_STRIDE-th frame against the earlier frames outside the recent window."""
    cfg = cfg or PrEvaluationConfig()
    n = len(sequence) if n_frames is None else min(n_frames, len(sequence))
    _fit_all(recognizers, sequence, vocabulary_stride, advance)
    describer = _Describer(recognizers)
    accs = _empty_runs(recognizers, n, True)
    counts = np.full(n, -1, np.int64)
    skipped: list[int] = []
    stamps = np.asarray(sequence.stamps_ns, np.int64)[:n]
    for i, frame in readable_frames(sequence, range(n), skipped):
        descs = describer(frame)
        max_id = recent_window_max_id(stamps, i, cfg.exclude_recent_frames, EXCLUDE_RECENT_S)
        is_query = i % QUERY_STRIDE == 0 and max_id >= 0 and np.all(np.isfinite(xy[i]))
        for name, rec in recognizers.items():
            d = descs[name]
            if isinstance(d, XpressDescriptor) and counts[i] < 0:
                counts[i] = d.cluster_count
            if is_query:
                t0 = time.perf_counter()
                matches = rec.query(d, k=1, max_id=max_id)
                _record(accs[name], i, matches, max_id, time.perf_counter() - t0)
            rec.add(i, d)
        if advance:
            advance(1)
    exp = PrExperiment("intra", sequence.name, sequence.name, xy[:n], xy[:n], cluster_counts=counts,
                       skipped_frames=len(skipped))
    return _finish(exp, recognizers, accs, describer, True)


def run_inter_session(database: Sequence, queries: Sequence, recognizers: dict[str, PlaceRecognizer],
                      db_xy: np.ndarray, query_xy: np.ndarray, cfg: PrEvaluationConfig | None = None,
                      vocabulary_stride: int = 5, advance: Callable[[int], None] | None = None,
                      n_frames: int | None = None) -> PrExperiment:
    """Queries every QUERY_STRIDE-th frame of ``queries`` against all of ``database``."""
    cfg = cfg or PrEvaluationConfig()
    n_db = len(database) if n_frames is None else min(n_frames, len(database))
    n_q = len(queries) if n_frames is None else min(n_frames, len(queries))
    _fit_all(recognizers, database, vocabulary_stride, advance)
    describer = _Describer(recognizers)
    skipped: list[int] = []
    for i, frame in readable_frames(database, range(n_db), skipped):
        descs = describer(frame)
        for name, rec in recognizers.items():
            rec.add(i, descs[name])
        if advance:
            advance(1)
    accs = _empty_runs(recognizers, n_q, False)
    counts = np.full(n_q, -1, np.int64)
    q_idx = [i for i in range(0, n_q, QUERY_STRIDE) if np.all(np.isfinite(query_xy[i]))]
    for i, frame in readable_frames(queries, q_idx, skipped):
        descs = describer(frame)
        for name, rec in recognizers.items():
            d = descs[name]
            if isinstance(d, XpressDescriptor):
                counts[i] = d.cluster_count
            t0 = time.perf_counter()
            matches = rec.query(d, k=1, max_id=None)
            _record(accs[name], i, matches, None, time.perf_counter() - t0)
        if advance:
            advance(1)
    exp = PrExperiment("inter", queries.name, database.name, query_xy[:n_q], db_xy[:n_db], cluster_counts=counts,
                       skipped_frames=len(skipped))
    return _finish(exp, recognizers, accs, describer, False)


def evaluate(exp: PrExperiment, radius_m: float) -> dict[str, tuple[PrMetrics, PrCurves]]:
    """The paper's metrics of every run of an experiment at one revisit radius."""
    out = {}
    for name, run in exp.runs.items():
        qxy = exp.query_xy[run.query_index]
        has = revisit_ground_truth(qxy, exp.database_xy, run.max_db_index, radius_m)
        mxy = np.full_like(qxy, np.nan)
        ok = run.match_index >= 0
        mxy[ok] = exp.database_xy[run.match_index[ok]]
        correct = match_is_correct(qxy, mxy, radius_m)
        out[name] = pr_metrics(run.scores, correct, has)
    return out


class PrSweepConfig(Section):
    """The values ``pr-eval --sweep`` tries (the XPRESS ablation, paper Table III); an empty list adds no rows.

    An experiment's settings, not a SLAM run's: ``pr-eval --sweep-grid FILE`` reads them from a file of
    their own (``configs/pr_sensitivity.yaml``)."""

    descriptor_sizes: list[int] = Field(default_factory=lambda: [10, 20, 100],
                                        description="xpress.descriptor_size values.")
    cluster_tolerances: list[int] = Field(default_factory=lambda: [1, 10, 100],
                                          description="xpress.cluster_count_tolerance values.")
    revisit_radii_m: list[float] = Field(default_factory=lambda: [10.0, 50.0, 200.0],
                                         description="Revisit radii (ringkey, referee, xpress).")
    min_cluster_sizes_px: list[int] = Field(default_factory=list, description="xpress.min_cluster_size_px values "
                                            "(not in the paper).")
    binary_thresholds: list[int] = Field(default_factory=list, description="xpress.binary_threshold values "
                                         "(not in the paper).")
    clutter_k: list[float] = Field(default_factory=list, description="xpress.clutter_k values (0 = the paper's "
                                   "fixed threshold).")
    polar_histograms: list[Literal["curve", "image"]] = Field(default_factory=list,
                                                              description="xpress.polar_histogram values.")


SWEEP_GRID = (("descriptor_size", "N", "descriptor_sizes"),
              ("cluster_count_tolerance", "p", "cluster_tolerances"),
              ("min_cluster_size_px", "min", "min_cluster_sizes_px"),
              ("binary_threshold", "thr", "binary_thresholds"),
              ("clutter_k", "k", "clutter_k"),
              ("polar_histogram", "hist", "polar_histograms"))
"""The XPRESS ablation: (XpressConfig field, run label, PrSweepConfig list of its values)."""


def sweep_recognizers(config: PlaceRecognitionConfig, sweep: PrSweepConfig,
                      methods: Iterable[str]) -> dict[str, PlaceRecognizer]:
    """The ablation grid (paper Table III): XPRESS descriptor sizes and cluster thresholds (and the
    extra rows of ``SWEEP_GRID``), plus the listed methods at their defaults (the revisit radius is
    swept at evaluation time)."""
    from . import make_place_recognizer

    recs: dict[str, PlaceRecognizer] = {m: make_place_recognizer(m, config) for m in methods}
    for name, _, _ in SWEEP_GRID:
        recs.update(sweep_variants(config, sweep, name))
    return recs


def sweep_variants(config: PlaceRecognitionConfig, sweep: PrSweepConfig,
                   parameter: str) -> dict[str, XpressRecognizer]:
    """The XPRESS variants of one row of ``SWEEP_GRID`` (an XpressConfig field), by run label."""
    name, label, values = next(row for row in SWEEP_GRID if row[0] == parameter)
    recs: dict[str, XpressRecognizer] = {}
    for v in getattr(sweep, values):
        c = config.model_copy(deep=True)
        setattr(c.xpress, name, type(getattr(c.xpress, name))(v))
        recs[f"xpress[{label}={v}]"] = XpressRecognizer(c)
    return recs


def summary_rows(exp: PrExperiment, results: dict[str, tuple[PrMetrics, PrCurves]], radius_m: float) -> list[dict]:
    """One row per method, shaped like the paper's Tables I / II (plus counts and describe time)."""
    from . import DISPLAY_NAMES

    rows = []
    for name, (m, _) in results.items():
        run = exp.runs[name]
        rows.append({
            "method": DISPLAY_NAMES.get(name, name), "key": name, "query": exp.query_name,
            "database": exp.database_name, "kind": exp.kind, "revisit_radius_m": radius_m,
            "time_ms": run.query_ms, "describe_ms": run.describe_ms, "auc": m.pr_auc, "f1": m.max_f1,
            "roc": m.roc_auc, "recall_at_1": m.recall_at_1, "f1_threshold": m.f1_threshold,
            "n_queries": m.n_queries, "n_with_revisit": m.n_with_revisit, "n_correct_top1": m.n_correct_top1,
            "n_database": run.n_database,
        })
    return rows


def sweep_rows(exp: PrExperiment, sweep: PrSweepConfig, radius_m: float, radius_methods: Iterable[str] = (
        "referee", "ringkey", "xpress")) -> list[dict]:
    """The ablation (paper Table III): revisit radius for the listed methods, descriptor size and
    cluster threshold for XPRESS, each evaluated at the default radius unless it is the swept value."""
    rows = []

    def add(group: str, value: float, key: str, radius: float) -> None:
        m, _ = evaluate_one(exp, key, radius)
        rows.append({"parameter": group, "value": value, "method": key, "revisit_radius_m": radius,
                     "auc": m.pr_auc, "f1": m.max_f1, "roc": m.roc_auc, "recall_at_1": m.recall_at_1})

    for r in sweep.revisit_radii_m:
        for key in radius_methods:
            if key in exp.runs:
                add("revisit_radius_m", r, key, r)
    for name, label, values in SWEEP_GRID:
        for v in getattr(sweep, values):
            if f"xpress[{label}={v}]" in exp.runs:
                add(name, v, f"xpress[{label}={v}]", radius_m)
    return rows


def evaluate_one(exp: PrExperiment, key: str, radius_m: float) -> tuple[PrMetrics, PrCurves]:
    """The metrics of one run of an experiment."""
    sub = PrExperiment(exp.kind, exp.query_name, exp.database_name, exp.query_xy, exp.database_xy,
                       {key: exp.runs[key]})
    return evaluate(sub, radius_m)[key]
