"""Why inter-session XPRESS retrieval fails: per query with a true revisit in the database session, the
cluster counts of the query and of its true place, the cosine similarity of the two V_ESS, what the
top-1 retrieval returned, and how far / how differently headed the two passes are.

    python benchmarks/inter_session_recognition.py data/single_island data/island_expedition
    python benchmarks/inter_session_recognition.py data/twins_island data/island_expedition --tolerance 20

Prints the Recall@1 of the queries with a true revisit within ``--radius`` (the place-recognition
revisit radius, 100 m default as in pr-eval) split by the reason a query failed: its true place
excluded by the cluster-count prefilter (|l_Q - l_DB| > p), or outranked by another place. Then the
recall by heading difference (same direction / crossing / opposite) and by distance of the two passes.
Ground truth from the simulator's true poses. Descriptors are computed for every database frame and
every 5th query frame (as pr-eval does).

The queries are scored as inter-session queries are (``multi_session.inter_session_place_recognition``:
with ``multi_session.shifted_queries``, XPRESS's best cosine over the shifted query centres);
``--no-shifts`` scores them from the own ship only, and ``--shift-grids`` adds the Recall@1 of other
grids of centres from the same ellipses ("25,50x8;100x16": rings of 25 and 50 m with 8 centres each,
then one ring of 100 m with 16; a trailing "p0.02" sets the penalty per 100 m: "25,50x8p0.02").
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from machine import describe_machine
from xpress_slam.datasets import open_sequence
from xpress_slam.geometry import wrap_angle
from xpress_slam.place_recognition import make_place_recognizer
from xpress_slam.place_recognition.base import l2_normalize
from xpress_slam.config import XpressSlamConfig
from xpress_slam.multisession.config import inter_session_place_recognition
from xpress_slam.place_recognition.xpress import (CURVE_AZIMUTHS, QUERY_SHIFTS, QueryShifts, XpressRecognizer,
                                                 polar_curve_histogram)


def describe(seq, indices, recognizer, sizes=(), grids=()):
    """(query vectors (frames, S, N) as the recognizer queries with them, cluster counts, {size: V_ESS
    with that many range bins}, [per grid: (frames, S, N) unit V_ESS from its shifted centres]) of the
    frames."""
    hist, count, other, shifted = [], [], {n: [] for n in sizes}, [[] for _ in grids]
    for k in indices:
        frame = seq[int(k)]
        d = recognizer.describe(frame)
        hist.append(recognizer.query_vectors(d))  # (vectors, penalties)
        count.append(d.cluster_count)
        for n in sizes:
            other[n].append(l2_normalize(polar_curve_histogram(d.ellipses, frame.image.shape[0], n,
                                                               CURVE_AZIMUTHS)))
        for g, grid in enumerate(grids):
            shifted[g].append(XpressRecognizer(recognizer.config, grid).query_vectors(d))
    return (_stack(hist), np.array(count), {n: np.array(v) for n, v in other.items()},
            [_stack(v) for v in shifted])


def _stack(pairs):
    """[(vectors (S, N), penalties (S,))] -> ((frames, S, N), (frames, S))."""
    return np.array([v for v, _ in pairs]), np.array([p for _, p in pairs])


def best_over_shifts(query: tuple[np.ndarray, np.ndarray], database: np.ndarray) -> np.ndarray:
    """(Q, D) best score over each query's S vectors (cosine minus the shift's penalty) against the
    database's own V_ESS, as ``XpressRecognizer.query`` scores."""
    vectors, penalty = query
    return (np.einsum("qsn,dn->qsd", vectors, database) - penalty[:, :, None]).max(axis=1)


def parse_grids(text: str, base: QueryShifts = QUERY_SHIFTS) -> list[QueryShifts]:
    """"25,50x8;100x16" -> those rings of shifted query centres (the rest as ``base``)."""
    out = []
    for item in filter(None, (t.strip() for t in text.split(";"))):
        item, _, pen = item.partition("p")
        radii, _, n = item.partition("x")
        out.append(QueryShifts(radii_m=tuple(float(r) for r in radii.split(",") if r),
                               directions=int(n or base.directions),
                               penalty_per_100m=float(pen) if pen else base.penalty_per_100m))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("query", type=Path)
    ap.add_argument("database", type=Path)
    ap.add_argument("--radius", type=float, default=100.0, help="Revisit radius (m).")
    ap.add_argument("--tolerance", type=int, default=None, help="Cluster-count tolerance p (default: config).")
    ap.add_argument("--min-cluster", type=int, default=None, help="XPRESS minimum cluster size (px).")
    ap.add_argument("--descriptor-size", type=int, default=None, help="XPRESS V_ESS range bins.")
    ap.add_argument("--sweep-sizes", default="", help="Also Recall@1 with these numbers of range bins "
                    "(comma-separated), from the same ellipses.")
    ap.add_argument("--stride", type=int, default=5, help="Every n-th query frame.")
    ap.add_argument("--no-shifts", action="store_true", help="Query from the own ship only "
                    "(multi_session.shifted_queries off).")
    ap.add_argument("--shift-grids", default="", help="Also Recall@1 with these grids of shifted query "
                    "centres: 'radii x directions', ';'-separated (e.g. '25,50x8;100x16').")
    args = ap.parse_args()

    full = XpressSlamConfig()
    full.multi_session.shifted_queries = not args.no_shifts
    xc = full.place_recognition.xpress
    if args.tolerance is not None:
        xc.cluster_count_tolerance = args.tolerance
    if args.min_cluster is not None:
        xc.min_cluster_size_px = args.min_cluster
    if args.descriptor_size is not None:
        xc.descriptor_size = args.descriptor_size
    cfg = inter_session_place_recognition(full)
    p = cfg.xpress.cluster_count_tolerance
    rec = make_place_recognizer("xpress", cfg)
    q_seq, d_seq = open_sequence(args.query), open_sequence(args.database)
    q_idx = np.arange(0, len(q_seq), args.stride)
    d_idx = np.arange(len(d_seq))
    qt = q_seq.ground_truth.interpolate(q_seq.stamps_ns[q_idx])
    dt = d_seq.ground_truth.interpolate(d_seq.stamps_ns[d_idx])
    sizes = [int(v) for v in args.sweep_sizes.split(",") if v]
    grids = parse_grids(args.shift_grids)
    qh, qc, q_other, q_grids = describe(q_seq, q_idx, rec, sizes, grids)
    db_rec = make_place_recognizer("xpress", full.place_recognition)  # the database frames: own ship only
    dh, dc, d_other, _ = describe(d_seq, d_idx, db_rec, sizes)
    dh = dh[0][:, 0]

    dist, true_k = cKDTree(dt.xy).query(qt.xy)
    has = dist <= args.radius
    sim = best_over_shifts(qh, dh)  # cosine similarity of every query against every database frame
    window = np.array([rec.tolerance(int(c)) for c in qc])  # the recognizer's own window per query
    allowed = np.abs(qc[:, None] - dc[None, :]) <= window[:, None]
    top1 = np.where(allowed, sim, -np.inf).argmax(axis=1)
    top1_ok = np.hypot(*(dt.xy[top1] - qt.xy).T) <= args.radius
    top1_ok &= np.isfinite(np.where(allowed, sim, -np.inf).max(axis=1))
    # the best database frame within the radius: the one a correct retrieval could have returned
    near = np.hypot(*(dt.xy[None, :, :] - qt.xy[:, None, :]).transpose(2, 0, 1)) <= args.radius
    best_near = np.where(near, sim, -np.inf).argmax(axis=1)
    excluded = ~np.any(near & allowed, axis=1)
    heading = np.rad2deg(np.abs(wrap_angle(qt.yaw - dt.yaw[true_k])))

    n = int(has.sum())
    print(describe_machine())
    print(f"{args.query.name} ({len(q_idx)} queries) vs {args.database.name} ({len(d_idx)} frames): "
          f"{n} queries with a true revisit within {args.radius:.0f} m; cluster-count window max(p, r l_Q) with "
          f"p = {p}, r = {cfg.xpress.cluster_count_relative:g}, "
          f"minimum cluster {cfg.xpress.min_cluster_size_px} px, {cfg.xpress.descriptor_size} range bins; "
          + (f"query centres: own ship + rings {list(QUERY_SHIFTS.radii_m)} m x "
             f"{QUERY_SHIFTS.directions}, penalty {QUERY_SHIFTS.penalty_per_100m:g} per 100 m"
             if cfg.xpress.query_shifts else "query from the own ship only"))
    print(f"Recall@1: {top1_ok[has].mean():.3f}")
    k = full.backend.candidates.top_k
    topk = np.argsort(-np.where(allowed, sim, -np.inf), axis=1, kind="stable")[:, :k]
    topk_ok = (np.take_along_axis(np.hypot(*(dt.xy[None, :, :] - qt.xy[:, None, :]).transpose(2, 0, 1)), topk, 1)
               <= args.radius).any(axis=1)
    print(f"Recall@{k} (backend.candidates.top_k, the matches a multi-session run verifies per session): {topk_ok[has].mean():.3f}")
    fail = has & ~top1_ok
    print(f"failed queries: {int(fail.sum())}; of them every true place excluded by the count prefilter: "
          f"{int((fail & excluded).sum())}, outranked by another place: {int((fail & ~excluded).sum())}")
    shift = qc[has] - dc[best_near[has]]
    print(f"cluster count query - true place: median {np.median(shift):+.1f}, mean |shift| "
          f"{np.mean(np.abs(shift)):.1f}; query counts median {np.median(qc[has]):.0f}, database "
          f"{np.median(dc[best_near[has]]):.0f}")
    print(f"cosine similarity to the true place {np.median(sim[has, best_near[has]]):.3f} (median) vs to "
          f"the top-1 of the failed ones {np.median(sim[fail, top1[fail]]) if fail.any() else float('nan'):.3f}")
    print("| fixed cluster-count window p | Recall@1 |")
    print("|---|---|")
    for tol in (0, 5, 10, 20, 40, 10**6):
        ok = np.where(np.abs(qc[:, None] - dc[None, :]) <= tol, sim, -np.inf)
        hit = (np.hypot(*(dt.xy[ok.argmax(axis=1)] - qt.xy).T) <= args.radius) & np.isfinite(ok.max(axis=1))
        print(f"| {tol if tol < 10**6 else 'off'} | {hit[has].mean():.3f} |")
    if sizes:
        print("| range bins | Recall@1 |")
        print("|---|---|")
    for n in sizes:
        ok = np.where(allowed, q_other[n] @ d_other[n].T, -np.inf)
        hit = (np.hypot(*(dt.xy[ok.argmax(axis=1)] - qt.xy).T) <= args.radius) & np.isfinite(ok.max(axis=1))
        print(f"| {n} | {hit[has].mean():.3f} |")
    if grids:
        print("| shifted query centres (rings m x directions) | Recall@1 |")
        print("|---|---|")
    for grid, qv in zip(grids, q_grids):
        ok = np.where(allowed, best_over_shifts(qv, dh), -np.inf)
        hit = (np.hypot(*(dt.xy[ok.argmax(axis=1)] - qt.xy).T) <= args.radius) & np.isfinite(ok.max(axis=1))
        label = ",".join(f"{r:g}" for r in grid.radii_m) or "none"
        print(f"| {label} x {grid.directions}, penalty {grid.penalty_per_100m:g} / 100 m "
              f"| {hit[has].mean():.3f} |")
    buckets("heading difference", heading, ((0, 30), (30, 150), (150, 181)), "deg", has, top1_ok)
    buckets("distance of the passes", dist, ((0, 25), (25, 50), (50, 100.01)), "m", has, top1_ok)


def buckets(title: str, value: np.ndarray, edges, unit: str, has: np.ndarray, ok: np.ndarray) -> None:
    """Recall@1 of the queries with a revisit, per interval of ``value``."""
    print(f"| {title} | queries | Recall@1 |")
    print("|---|---|---|")
    for lo, hi in edges:
        sel = has & (value >= lo) & (value < hi)
        r = f"{ok[sel].mean():.3f}" if sel.any() else "n/a"
        print(f"| {lo:.0f}-{int(hi):d} {unit} | {int(sel.sum())} | {r} |")

if __name__ == "__main__":
    main()
