"""Writing place-recognition results: the paper-shaped table columns (written by ``io.tables.write_table``),
per-query CSVs and the curves."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from ..place_recognition.experiment import MethodRun
from .tables import write_json

TABLE_COLUMNS = [("method", "Method"), ("time_ms", "Time (ms)"), ("auc", "AUC"), ("f1", "F1"), ("roc", "ROC"),
                 ("recall_at_1", "Recall@1"), ("describe_ms", "Describe (ms)"), ("n_queries", "Queries"),
                 ("n_with_revisit", "With revisit")]
SWEEP_COLUMNS = [("parameter", "Parameter"), ("value", "Value"), ("method", "Method"), ("auc", "AUC"),
                 ("f1", "F1"), ("roc", "ROC"), ("recall_at_1", "Recall@1")]


def write_queries(run_dir: str | Path, run: MethodRun, query_xy: np.ndarray, db_xy: np.ndarray) -> Path:
    """``queries_<method>.csv``: every query's top-1 match, score, yaw and the GPS distance between them."""
    safe = run.method.replace("[", "_").replace("]", "").replace("=", "")
    path = Path(run_dir) / f"queries_{safe}.csv"
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["query_index", "match_index", "score", "yaw_rad", "max_db_index", "distance_m"])
        for j, (q, m, s, y) in enumerate(zip(run.query_index, run.match_index, run.scores, run.yaw_rad)):
            dist = float(np.hypot(*(query_xy[q] - db_xy[m]))) if m >= 0 else float("nan")
            mx = "" if run.max_db_index is None else int(run.max_db_index[j])
            w.writerow([int(q), int(m), f"{s:.6g}", f"{y:.6g}", mx, f"{dist:.2f}"])
    return path


def write_curves(run_dir: str | Path, curves: dict[str, Any]) -> Path:
    """``curves.json``: thresholds, precision, recall and false alarm rate per method."""
    data = {name: {"thresholds": c.thresholds, "precision": c.precision, "recall": c.recall, "fpr": c.fpr}
            for name, c in curves.items()}
    return write_json(Path(run_dir) / "curves.json", data)
