"""Place-recognition evaluation as in the XPRESS paper (IV-B/C), counted Scan Context style. Pure maths.

Every query has its top-1 match and that match's score (higher = more similar). Ground truth comes
from the GPS positions of the frames: the match is **correct** when the two positions are within
``revisit_radius_m``; the query **has a revisit** when some database frame it was allowed to match
(intra-session: not in the recent window) is within that radius.

At an acceptance threshold t a query's top-1 match is accepted when its score >= t, and

* TP = accepted and correct; FP = accepted and not correct;
* FN = rejected and the query has a revisit; TN = rejected and it has none;
* precision = TP / (TP + FP) (1 when nothing is accepted), recall = TPR = TP / (TP + FN),
  false alarm rate FPR = FP / (FP + TN).

The threshold sweeps every distinct score, from "reject all" (t = +inf) to "accept all" (the
lowest score); a query that got no match at all (empty candidate set) is rejected at every t.
PR-AUC is the trapezoid area under precision(recall), ROC-AUC under TPR(FPR), both including the
"reject all" end point (recall 0, precision 1; FPR 0, TPR 0). F1 is the maximum over thresholds of
2PR / (P + R). Recall@1 = (queries whose top-1 is correct) / (queries with a revisit), threshold-free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree


def revisit_ground_truth(query_xy: np.ndarray, db_xy: np.ndarray, max_db_index: np.ndarray | None,
                         radius_m: float) -> np.ndarray:
    """True per query when a database position with index <= max_db_index[q] lies within radius_m.

    ``max_db_index`` None: the whole database is eligible (inter-session). NaN positions never match.
    """
    query_xy = np.asarray(query_xy, float)
    db_xy = np.asarray(db_xy, float)
    out = np.zeros(len(query_xy), bool)
    ok_db = np.flatnonzero(np.all(np.isfinite(db_xy), axis=1))
    if len(ok_db) == 0:
        return out
    tree = cKDTree(db_xy[ok_db])
    for q, xy in enumerate(query_xy):
        if not np.all(np.isfinite(xy)):
            continue
        near = ok_db[np.asarray(tree.query_ball_point(xy, radius_m), dtype=np.int64)]
        if max_db_index is None:
            out[q] = len(near) > 0
        else:
            out[q] = bool(np.any(near <= max_db_index[q]))
    return out


def match_is_correct(query_xy: np.ndarray, match_xy: np.ndarray, radius_m: float) -> np.ndarray:
    """True where the matched frame's position is within radius_m of the query's (NaN -> False)."""
    d = np.hypot(*(np.asarray(query_xy, float) - np.asarray(match_xy, float)).T)
    return np.isfinite(d) & (d <= radius_m)


@dataclass
class PrCurves:
    """Counts and rates per threshold, first entry "reject all", last "accept all"."""

    thresholds: np.ndarray
    tp: np.ndarray
    fp: np.ndarray
    fn: np.ndarray
    tn: np.ndarray
    precision: np.ndarray
    recall: np.ndarray
    fpr: np.ndarray

    @property
    def f1(self) -> np.ndarray:
        p, r = self.precision, self.recall
        return np.where(p + r > 0, 2 * p * r / np.where(p + r > 0, p + r, 1), 0.0)


@dataclass
class PrMetrics:
    """The paper's numbers for one method on one query set."""

    pr_auc: float
    max_f1: float
    f1_threshold: float
    roc_auc: float
    recall_at_1: float
    n_queries: int
    n_with_revisit: int
    n_correct_top1: int


def pr_curves(scores: np.ndarray, correct: np.ndarray, has_revisit: np.ndarray) -> PrCurves:
    """The threshold sweep over top-1 scores (NaN / -inf score = no match, never accepted)."""
    scores = np.asarray(scores, float)
    correct = np.asarray(correct, bool)
    has_revisit = np.asarray(has_revisit, bool)
    if not (scores.shape == correct.shape == has_revisit.shape):
        raise ValueError("scores, correct and has_revisit must have the same length")
    valid = np.isfinite(scores)
    order = np.argsort(-np.where(valid, scores, -np.inf), kind="stable")
    order = order[valid[order]]
    s = scores[order]
    # one threshold per distinct score: accept everything with score >= t
    last_of_group = np.r_[s[1:] != s[:-1], True] if len(s) else np.zeros(0, bool)
    c = correct[order]
    acc_tp = np.cumsum(c)[last_of_group]
    acc_fp = np.cumsum(~c)[last_of_group]
    acc_rev = np.cumsum(has_revisit[order])[last_of_group]
    acc_n = np.cumsum(np.ones(len(s), int))[last_of_group]
    total_rev = int(has_revisit.sum())
    total_norev = int((~has_revisit).sum())
    tp = np.r_[0, acc_tp]
    fp = np.r_[0, acc_fp]
    rej_rev = total_rev - np.r_[0, acc_rev]
    rej_norev = total_norev - (np.r_[0, acc_n] - np.r_[0, acc_rev])
    fn, tn = rej_rev, rej_norev
    thresholds = np.r_[np.inf, s[last_of_group]]
    precision = np.where(tp + fp > 0, tp / np.maximum(tp + fp, 1), 1.0)
    recall = np.where(tp + fn > 0, tp / np.maximum(tp + fn, 1), 0.0)
    fpr = np.where(fp + tn > 0, fp / np.maximum(fp + tn, 1), 0.0)
    return PrCurves(thresholds, tp, fp, fn, tn, precision.astype(float), recall.astype(float), fpr.astype(float))


def _trapezoid(y: np.ndarray, x: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x))) if len(x) > 1 else 0.0


def pr_metrics(scores: np.ndarray, correct: np.ndarray, has_revisit: np.ndarray) -> tuple[PrMetrics, PrCurves]:
    """PR-AUC, max F1 (and its threshold), ROC-AUC and Recall@1 of one query set.

    A metric the query set cannot define is NaN (shown as n/a), never 0: without a query that has a
    revisit there is no recall (PR-AUC, F1, Recall@1); the ROC-AUC needs queries of both kinds, with
    and without a revisit.
    """
    curves = pr_curves(scores, correct, has_revisit)
    f1 = curves.f1
    best = int(np.argmax(f1)) if len(f1) else 0
    correct = np.asarray(correct, bool) & np.isfinite(np.asarray(scores, float))
    n_rev = int(np.sum(has_revisit))
    n_norev = int(len(has_revisit) - n_rev)
    nan = float("nan")
    metrics = PrMetrics(
        pr_auc=_trapezoid(curves.precision, curves.recall) if n_rev else nan,
        max_f1=float(f1[best]) if len(f1) and n_rev else nan,
        f1_threshold=float(curves.thresholds[best]) if len(f1) and n_rev else nan,
        roc_auc=_trapezoid(curves.recall, curves.fpr) if n_rev and n_norev else nan,
        recall_at_1=float(correct.sum() / n_rev) if n_rev else nan,
        n_queries=int(len(correct)),
        n_with_revisit=n_rev,
        n_correct_top1=int(correct.sum()),
    )
    return metrics, curves
