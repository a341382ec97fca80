"""``report.html``: one self-contained page per run (figures embedded), rendered with Jinja2.

Each page has a one-line verdict in plain words, the summary table, the figures of the run folder,
the loop decisions by reason (SLAM), the list of files and the effective configuration. The batch
page links the report of each sequence. The verdict and the tables are built here from result data
(``SlamResult``, place-recognition rows, batch rows); the template is ``templates/report.html.j2``.
"""

from __future__ import annotations

import base64
import math
import os
import re
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence

import numpy as np

from ..covariance import position_sigma_m
from ..evaluation.gps_check import MAX_SHIP_SPEED_M_S
from ..evaluation.loops import WRONG_LOOP_ERROR_DEG, WRONG_LOOP_ERROR_M
from .tables import NOT_AVAILABLE, counted, fmt

if TYPE_CHECKING:
    from ..backend.loop_closure import MatchCandidate
    from ..config import XpressSlamConfig
    from ..evaluation.trajectory import TrajectoryMetrics
    from ..multisession.core import MultiSessionResult
    from ..pipeline import SlamResult

FILE_DESCRIPTIONS = {
    "odometry": "odometry-only poses (frame 'odom': first pose = origin)",
    "optimized": "loop-closed poses, same frame",
    "optimized_covariance": "each loop-closed pose's marginal covariance, same frame (first pose held)",
    "gps_reference": "GPS at the radar stamps, carried into the 'odom' frame; yaw = course over ground",
    "odometry_enu": "odometry aligned to local east-north metres",
    "optimized_enu": "loop-closed poses aligned to local east-north metres",
    "gps_reference_enu": "GPS at the radar stamps in local east-north metres",
    "ground_truth": "true poses (simulator) in local east-north metres",
    "tracks.geojson": "every track as WGS84 latitude/longitude (QGIS, geojson.io)",
    "tracks.gpx": "every track as GPX (chart plotters, GPS tools)",
    "map.ply": "the radar map: registered keyframe points, local east-north metres",
    "map.png": "the radar map with the loop-closed track and its 3-sigma ellipses",
    "map.tif": "the radar map as a GeoTIFF in the run's local projection",
    "loops.csv": "every loop candidate: scores, decision, reason",
    "sessions.png": "every session on one map, the inter-session loops drawn",
    "map.npz": "the anchored sessions' keyframes: what `xpress-slam localize` reads",
    "graph.g2o": "the pose graph (g2o)",
    "metrics.json": "all numbers of this run",
    "config.yaml": "the effective configuration",
    "trajectories.png": "GPS, odometry and loop-closed tracks with the loop edges",
    "trajectory.png": "the estimate over the GPS",
    "error_over_distance.png": "position error over distance travelled",
    "loop_candidates.png": "loop candidates on the map, coloured by decision",
    "results.md": "the place-recognition table (also .csv, .json)",
    "pr_curve.png": "precision-recall curves", "roc_curve.png": "ROC curves",
    "curves.json": "the curves' points", "summary.csv": "one row per sequence (also .md, .json)",
    "summary.json": "the summary's rows (place recognition: and the query counts)", "sweep.md": "the ablation table (also .csv, .json)",
    # the same tables in their other formats (by stem), and the files of the other commands' folders
    "summary": "one row per sequence, the same table as summary.csv", "results": "the place-recognition table",
    "sweep": "the ablation table", "runs": "one row per (setting, sequence)", "settings": "one row per setting: "
    "the mean headline metrics", "sweep.png": "the headline metrics per setting", "grid.yaml": "the grid swept",
    "localized": "the session placed in the map (frame 'map')", "localized_enu": "the same in local east-north metres",
    "errors.csv": "per frame: time and position error against GPS", "candidates.csv": "every loop candidate to the "
    "map: scores, decision, reason", "localization_error.png": "position error over time, the fixes marked",
}


_NUMBER = re.compile(r"[-+]?\d")
_TRAILING = {"of", "frame", "within", "by", "the", "at", "is"}


def reason_kind(reason: str) -> str:
    """A decision reason without its numbers: 'overlap 0.47 < 0.50' -> 'overlap', 'too far apart: 50 m > 40 m'
    -> 'too far apart', 'verified, consistent within 3 m' -> 'verified, consistent'."""
    text = reason.split(":")[0]
    m = _NUMBER.search(text)
    words = (text[:m.start()] if m else text).replace("<", " ").replace(">", " ").split()
    while words and words[-1].strip(",").lower() in _TRAILING:
        words.pop()
    return " ".join(words).strip(" ,") or reason.strip() or "(no reason)"


def reason_tally(candidates: Iterable[MatchCandidate]) -> list[tuple[str, str, int]]:
    """(decision, reason kind, count) over loop candidates, most frequent first."""
    counts = Counter((c.result.decision, reason_kind(c.result.reason)) for c in candidates)
    return [(d, r, n) for (d, r), n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))]


INTERRUPTED_AFTER = "Interrupted after {n} frames: this run is not complete."


def slam_verdict(result: SlamResult) -> str:
    """What loop closure did in a SLAM run, in a sentence; over how many frames the ATE is when the GPS
    does not cover them all; first of all whether the run was interrupted (and how to continue it)."""
    text = _loop_closure_verdict(result)
    if getattr(result, "interrupted", False):
        resume = (" Continue it with xpress-slam run --resume on this folder." if result.checkpoint is not None
                  else "")
        text = f"{INTERRUPTED_AFTER.format(n=result.n_frames)}{resume} Of those frames, {text}"
    m = result.metrics_optimized
    if m is not None and getattr(m, "n_frames_without_gps", 0):
        text += f" The ATE is over the {m.n_frames_used} of {m.n_frames} frames with GPS."
    return text


def _loop_closure_verdict(result: SlamResult) -> str:
    n_acc, n_cand = len(result.accepted), len(result.candidates)
    mo, mc = result.metrics_odometry, result.metrics_optimized
    if n_cand == 0:
        return (f"no loop candidate: none of the {result.n_keyframes} keyframes found an earlier place it "
                "resembles outside the recent window, so the odometry stands"
                + (f" (ATE {mo.ate_rmse_m:.2f} m)." if mo is not None else "."))
    if n_acc == 0:
        rejected = [(r, n) for d, r, n in reason_tally(result.candidates) if d != "accepted"]
        why = ", ".join(f"{r} ({n})" for r, n in rejected[:3])
        return f"no loop accepted: {n_cand} candidates rejected as {why}" + (
            f"; the odometry stands (ATE {mo.ate_rmse_m:.2f} m)." if mo is not None else ".")
    loops = counted(n_acc, "loop")
    wrong = result.n_wrong_loops
    tail = "" if wrong is None else f" ({wrong} of them wrong against the ground truth)" if wrong else \
        " (none wrong against the ground truth)"
    if mo is None or mc is None:
        return f"loop closure added {loops}{tail}; no GPS, so the ATE is not known."
    before, after = mo.ate_rmse_m, mc.ate_rmse_m
    if after < before * 0.99:
        verb = "lowered"
    elif after > before * 1.01:
        verb = "raised"
    else:
        return f"loop closure left the ATE at {after:.2f} m with {loops}{tail}."
    return f"loop closure {verb} the ATE from {before:.2f} to {after:.2f} m with {loops}{tail}."


def slam_summary_rows(result: SlamResult) -> list[tuple[str, str, str]]:
    """(quantity, odometry only, loop-closed) with one value per cell: the CLI table and the report."""
    mo, mc = result.metrics_odometry, result.metrics_optimized
    rows: list[tuple[str, str, str]] = []
    if mo is not None and mc is not None:
        rows += [(f"ATE RMSE, {mo.alignment} (m)", fmt(mo.ate_rmse_m), fmt(mc.ate_rmse_m)),
                 ("ATE max (m)", fmt(mo.ate_max_m), fmt(mc.ate_max_m)),
                 ("drift (%)", fmt(mo.drift_pct), fmt(mc.drift_pct)),
                 ("drift (deg/100 m)", fmt(mo.drift_deg_per_100m, 3), fmt(mc.drift_deg_per_100m, 3)),
                 ("ATE reduction (%)", "", fmt(result.ate_reduction_pct, 1))]
    else:
        rows.append(("ATE RMSE (m)", "no GPS", "no GPS"))
    cov = getattr(result.optimization, "covariances", None)
    if cov is not None and len(cov):
        sigma = position_sigma_m(cov[:result.n_frames])  # 1 sigma along the worst direction (the map's ellipses: 3)
        rows += [("position sigma, median (m)", "", fmt(float(np.median(sigma)))),
                 ("position sigma, max (m)", "", fmt(float(sigma.max())))]
    rows += [("loops accepted", "", str(len(result.accepted))),
             ("loop candidates", "", str(len(result.candidates)))]
    ev = result.loop_evaluation
    if ev is not None:
        c = ev.config
        rows += [(f"wrong loops (pose > {WRONG_LOOP_ERROR_M:g} m or {WRONG_LOOP_ERROR_DEG:g} deg off, truth)", "",
                  str(ev.n_wrong)),
                 ("loop pose error, median (m)", "", fmt(ev.error_m_median)),
                 ("loop pose error, max (m)", "", fmt(ev.error_m_max)),
                 ("loop true distance, median (m)", "", fmt(ev.true_distance_m_median, 0)),
                 ("loop true distance, max (m)", "", fmt(ev.true_distance_m_max, 0)),
                 (f"loop recall, revisits within {c.recall_radius_m:g} m (%)", "",
                  fmt(100 * ev.recall, 1)),
                 ("keyframes with a true revisit", "", str(ev.n_revisit_keyframes)),
                 ("keyframes with a correct loop", "", str(ev.n_recalled))]
    t = result.timings_s
    rows += [("frames", str(result.n_frames), ""), ("keyframes", "", str(result.n_keyframes)),
             ("frames skipped (unreadable)", str(result.n_skipped), ""),
             ("time odometry (s)", fmt(t.get("odometry"), 1), ""),
             ("time loop closure (s)", "", fmt(t.get("descriptor", 0) + t.get("retrieval", 0)
                                              + t.get("verification", 0), 1)),
             ("time optimisation (s)", "", fmt(t.get("optimization"), 2)),
             ("frames per second", "", fmt(result.frames_per_second, 1))]
    return rows


def gps_table(metrics: Any) -> list[dict[str, Any]]:
    """The table "About the GPS" when the reference is not all the GPS of every frame: the fixes rejected
    as implausible (each named with its file, line and reason) and the frames without a GPS position."""
    if metrics is None or not (metrics.gps_rejected or metrics.n_frames_without_gps):
        return []
    rows = [("frames with a GPS position (the metrics are over these)",
             f"{metrics.n_frames_used} of {metrics.n_frames}")]
    rows += [(f"fix rejected: {r.where}", r.reason) for r in metrics.gps_rejected[:GPS_REJECTED_SHOWN]]
    if len(metrics.gps_rejected) > GPS_REJECTED_SHOWN:
        rows.append((f"and {len(metrics.gps_rejected) - GPS_REJECTED_SHOWN} more fixes rejected",
                     "metrics.json: gps_fixes_rejected"))
    return [{"title": "About the GPS", "header": ["", ""], "rows": rows,
             "note": f"fixes inconsistent with their neighbours (a ship stays below {MAX_SHIP_SPEED_M_S:g} m/s), "
                     "0, 0 no-fix rows and repeated stamps are left out of the reference"}]


GPS_REJECTED_SHOWN = 20
"""Rejected GPS fixes named in a report (all of them in metrics.json)."""


def _figure(path: Path) -> dict[str, str]:
    return {"name": path.name, "data": base64.b64encode(path.read_bytes()).decode("ascii")}


def _describe(name: str, descriptions: dict[str, str] | None = None) -> str:
    known = {**FILE_DESCRIPTIONS, **(descriptions or {})}
    if name in known:
        return known[name]
    stem = name.split(".")[0].removesuffix("_times")
    what = known.get(stem, "")
    if name.endswith("_times.txt"):
        return f"stamps (s) of the KITTI rows of {stem}" if what else "KITTI stamps (s)"
    if name.endswith(".kitti") and what:
        return f"{what}; KITTI rows"
    if name.startswith("queries_") and name.endswith(".csv"):
        return "every query's top-1 match, score, yaw and GPS distance"
    if name.startswith("xpress_frame_"):
        return "XPRESS ellipses over a frame, cluster count, V_ESS"
    return what


def render_report(path: str | Path, title: str, verdict: str, tables: Sequence[dict[str, Any]] = (),
                  figures: Sequence[Path] = (), subtitle: str = "", config_text: str = "",
                  list_files: bool = True, descriptions: dict[str, str] | None = None) -> Path:
    """Render the template into ``path``: ``tables`` are ``{"title", "header", "rows", "note"}`` (a cell may
    be ``{"text", "href"}`` for a link), ``figures`` PNG files embedded as base64; ``descriptions`` of the
    listed files by name or stem, over ``FILE_DESCRIPTIONS``."""
    import jinja2

    from .. import __version__

    path = Path(path)
    env = jinja2.Environment(loader=jinja2.PackageLoader("xpress_slam.io", "templates"),
                             autoescape=jinja2.select_autoescape(["html", "j2"]))
    files = []
    if list_files:
        files = [(p.name, _describe(p.name, descriptions)) for p in sorted(path.parent.iterdir())
                 if p.is_file() and p.name != path.name and not p.name.startswith(".")]
    html = env.get_template("report.html.j2").render(
        title=title, subtitle=subtitle, verdict=verdict, tables=list(tables),
        figures=[_figure(Path(f)) for f in figures if Path(f).is_file()], files=files,
        config_text=config_text, version=__version__)
    path.write_text(html, encoding="utf-8")
    return path


def _config_text(config: XpressSlamConfig | None) -> str:
    if config is None:
        return ""
    from ..config import config_to_yaml

    return config_to_yaml(config)


SLAM_FIGURES = ("trajectories.png", "map.png", "error_over_distance.png", "loop_candidates.png")


def write_slam_report(run_dir: str | Path, result: SlamResult, config: XpressSlamConfig | None = None,
                      session: dict[str, Any] | None = None) -> Path:
    """``report.html`` of a SLAM run folder (written after every other file of the run); with ``session``
    (the ``multi_session`` entry of its metrics.json: a row of ``MultiSessionResult.session_rows`` and the
    map's sessions) the page of one session of a multi-session map, which says so and in which frame."""
    run_dir = Path(run_dir)
    tables = [{"title": "Summary" if session is None else "Summary of the session alone (its own alignment)",
               "header": ["quantity", "odometry only", "loop-closed"], "rows": slam_summary_rows(result)}]
    title, verdict, descriptions = f"SLAM run: {result.sequence_name}", slam_verdict(result), None
    if session is not None:
        enu = (run_dir / "optimized_enu.tum").is_file()
        tables.insert(0, {"title": "In the multi-session map", "header": [h for _, h in MULTISESSION_COLUMNS],
                          "rows": session_table_rows([session]), "note": MULTISESSION_NOTE})
        title = f"session {result.sequence_name} of the multi-session map {' + '.join(session['sessions'])}"
        verdict = f"{session_verdict(session, enu)} Alone, {verdict}"
        descriptions = session_file_descriptions(session["frame"], enu)
    if getattr(result, "timing", None):
        tables.append(timing_table(result.timing))
    tables += bridged_table(result.summary().get("bridged_turns") or [])
    tables += gps_table(result.metrics_optimized)
    tally = reason_tally(result.candidates)
    if tally:
        tables.append({"title": "Loop decisions by reason", "header": ["decision", "reason", "candidates"],
                       "rows": [(d, r, str(n)) for d, r, n in tally],
                       "note": "every candidate with its numbers: loops.csv"})
    return render_report(run_dir / "report.html", title, verdict,
                         tables, [run_dir / f for f in SLAM_FIGURES],
                         subtitle=f"{counted(result.n_frames, 'frame')}, {counted(result.n_keyframes, 'keyframe')}",
                         config_text=_config_text(config), descriptions=descriptions)


MULTISESSION_COLUMNS = [("session", "session"), ("frames", "frames"), ("keyframes", "keyframes"),
                        ("anchored", "anchored"), ("frame", "frame"), ("inter_session_loops", "inter-session loops"),
                        ("intra_session_loops", "intra-session loops"), ("ate_alone_m", "ATE alone (m)"),
                        ("ate_in_map_m", "ATE in the map (m)"), ("ate_odometry_in_map_m", "odometry in the map (m)")]
MULTISESSION_NOTE = ("ATE in the map: after aligning the first session alone to its GPS; the odometry in the map "
                     "starts at the session's first pose there")


def session_table_rows(rows: Sequence[dict[str, Any]], link: bool = False) -> list[list[Any]]:
    """``MULTISESSION_COLUMNS`` of session rows; ``link``: each name links its sub-folder's report.html."""
    return [[({"text": r["session"], "href": f"{r['session']}/report.html"} if link else r["session"])
             if k == "session" else r[k] if k == "frame" else fmt(r[k]) for k, _ in MULTISESSION_COLUMNS]
            for r in rows]


def session_verdict(session: dict[str, Any], enu: bool) -> str:
    """What one session of a multi-session map is in the map, and which frame its folder is in."""
    name, first, names = session["session"], session["sessions"][0], session["sessions"]
    loops = session["inter_session_loops"]
    text = f"{name} is one of the {len(names)} sessions of the multi-session map {' + '.join(names)}"
    if not session["anchored"]:
        return (f"{text}, unanchored: no inter-session loops join it to the map, so every file here is in its own "
                f"frame ('{session['frame']}'), not placed in the map and not tied to its east-north frame.")
    if name == first:
        text += f"; it fixes the common frame ('map': its own odometry frame), {loops} inter-session loops join it"
    else:
        text += f", placed in {first}'s frame ('map') by {loops} inter-session loops"
    if session["ate_in_map_m"] is not None:
        text += f"; ATE in the map {fmt(session['ate_in_map_m'])} m after aligning {first} alone to its GPS"
    return text + ("; the *_enu files, tracks and map files are in local east-north metres through that alignment."
                   if enu else "; the map is not tied to the earth (no GPS on the first session).")


def session_file_descriptions(frame: str, enu: bool) -> dict[str, str]:
    """The file descriptions of a session's sub-folder that differ from a run alone's (``FILE_DESCRIPTIONS``)."""
    out = {"loops.csv": "the session's own loop candidates (within the session): scores, decision, reason"}
    if frame != "map":
        return {**out, "odometry": f"odometry-only poses in the session's own frame ('{frame}': first pose = origin)",
                "optimized": "loop-closed poses of the session alone, same frame (not placed in the map)",
                "map.ply": "the radar map: registered keyframe points, in the session's own frame"}
    out.update({"odometry": "odometry-only poses in the map's frame ('map'), started at the session's first pose there",
                "optimized": "loop-closed poses of the joint graph, frame 'map' (the first session's odometry frame)"})
    if enu:
        out.update({"gps_reference": "GPS at the radar stamps carried into 'map' (the first session's alignment)",
                    "odometry_enu": "the odometry in local east-north metres by the first session's alignment",
                    "optimized_enu": "the loop-closed poses in local east-north metres by the first session's "
                                     "alignment"})
    else:
        out["map.ply"] = "the radar map: registered keyframe points, in the map's frame ('map')"
    return out


def multisession_verdict(result: MultiSessionResult) -> str:
    """One sentence on a multi-session map: sessions placed, inter-session loops accepted and wrong."""
    placed = sum(bool(a) for a in result.anchored)
    wrong = result.n_wrong
    text = (f"{placed} of {len(result.anchored)} sessions placed in {result.names[0]}'s frame by "
            f"{len(result.accepted)} inter-session loops (of {len(result.candidates)} candidates"
            + ("" if wrong is None else f", {wrong} wrong against the ground truth") + ")")
    unanchored = [n for n, a in zip(result.names, result.anchored) if not a]
    return text + (f"; unanchored: {', '.join(unanchored)}." if unanchored else ".")


def write_multisession_report(run_dir: str | Path, result: MultiSessionResult,
                              config: XpressSlamConfig | None = None) -> Path:
    """``report.html`` of a multi-session run folder (a ``MultiSessionResult``; written last)."""
    run_dir = Path(run_dir)
    tables = [{"title": "Sessions", "header": [h for _, h in MULTISESSION_COLUMNS],
               "rows": session_table_rows(result.session_rows(), link=True),
               "note": f"{MULTISESSION_NOTE}; each session's own files (and report) in its sub-folder"}]
    tally = reason_tally(result.candidates)
    if tally:
        tables.append({"title": "Inter-session loop decisions by reason",
                       "header": ["decision", "reason", "candidates"],
                       "rows": [(d, r, str(n)) for d, r, n in tally],
                       "note": "every candidate with its two sessions and numbers: loops.csv"})
    return render_report(run_dir / "report.html", f"multi-session map: {' + '.join(result.names)}",
                         multisession_verdict(result), tables, [run_dir / "sessions.png"],
                         subtitle=f"{len(result.names)} sessions", config_text=_config_text(config))


def bridged_table(bridged: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """The table of the turns the odometry did not believe (``bridged_turns`` of metrics.json), if any."""
    if not bridged:
        return []
    return [{"title": "Turns bridged by the odometry", "header": ["frame", "stamp (ns)", "reason"],
             "rows": [(str(b["frame"]), str(b["stamp_ns"]), b["reason"]) for b in bridged],
             "note": "each pose is the constant-velocity prediction from the last good turn; the turn stayed out "
                     "of the map and was not the next turn's prior"}]


def odometry_verdict(metrics: TrajectoryMetrics | None, n_frames: int) -> str:
    """One sentence on an odometry run against GPS."""
    if metrics is None:
        return f"{counted(n_frames, 'frame')} of odometry; no GPS, so the drift is not known."
    ate = (f"ATE {fmt(metrics.ate_rmse_m)} m, {metrics.alignment} alignment, {metrics.n_frames_used} of "
           f"{counted(n_frames, 'frame')} with GPS")
    km = f"{metrics.path_length_m / 1000.0:.2f} km"
    if metrics.drift_pct is None or not math.isfinite(metrics.drift_pct):
        shortest = min((s.length_m for s in metrics.segments), default=float("nan"))
        return (f"the odometry's drift is not known: its {km} are shorter than the shortest drift segment "
                f"({shortest:g} m); {ate}.")
    return f"the odometry drifted {fmt(metrics.drift_pct)} % of the distance over {km} ({ate})."


def timing_table(record: dict[str, Any]) -> dict[str, Any]:
    """The report table of a run's radar timing (``odometry.timed.timing_record``): value, source, confidence."""
    cal = record.get("calibration") or {}
    rows = [(item, str(record[item]), record["source"][item],
             fmt((cal.get("confidence") or {}).get(item), 2) if cal else "-")
            for item in ("intra_scan_motion", "rotation_direction", "stamp_moment")]
    return {"title": "Radar timing", "header": ["item", "value", "source", "confidence of the calibration"],
            "rows": rows, "note": "files / config: stated; found: from the first turns; assumed: the reader's "
                                  "default (docs/intra_scan_motion.md)"}


def write_odometry_report(run_dir: str | Path, sequence_name: str, summary: dict[str, Any],
                          metrics: TrajectoryMetrics | None = None, ground_truth_metrics: TrajectoryMetrics | None = None,
                          config: XpressSlamConfig | None = None, timing: dict[str, Any] | None = None,
                          interrupted: bool = False) -> Path:
    """``report.html`` of an odometry run folder (``interrupted``: the run was stopped, and the page says so)."""
    run_dir = Path(run_dir)
    rows = [("frames", str(summary.get("n_frames"))), ("frames degenerate", str(summary.get("n_degenerate"))),
            ("frames skipped (unreadable)", str(summary.get("n_skipped")))]
    for label, m in (("GPS", metrics), ("truth", ground_truth_metrics)):
        if m is not None:
            rows += [(f"{label}: ATE RMSE, {m.alignment} (m)", fmt(m.ate_rmse_m)),
                     (f"{label}: drift (%)", fmt(m.drift_pct)),
                     (f"{label}: drift (deg/100 m)", fmt(m.drift_deg_per_100m, 3))]
    tables = [{"title": "Summary", "header": ["quantity", "value"], "rows": rows}, *gps_table(metrics),
              *bridged_table(summary.get("bridged_turns") or [])]
    if timing:
        tables.append(timing_table(timing))
    n_frames = int(summary.get("n_frames") or 0)
    verdict = odometry_verdict(metrics, n_frames)
    if interrupted:
        verdict = f"{INTERRUPTED_AFTER.format(n=n_frames)} Of those, {verdict}"
    return render_report(run_dir / "report.html", f"odometry run: {sequence_name}", verdict, tables,
                         [run_dir / "trajectory.png", run_dir / "error_over_distance.png"],
                         config_text=_config_text(config))


PR_COLUMNS = [("method", "Method"), ("time_ms", "Time (ms)"), ("auc", "AUC"), ("f1", "F1"), ("roc", "ROC"),
              ("recall_at_1", "Recall@1"), ("describe_ms", "Describe (ms)")]


def pr_verdict(rows: Sequence[dict[str, Any]]) -> str:
    """One sentence on a place-recognition evaluation: the best method by PR-AUC, and what is undefined."""
    if not rows:
        return "no method was evaluated."
    n_q, n_rev = rows[0].get("n_queries"), rows[0].get("n_with_revisit")

    def key(r: dict[str, Any]) -> float:
        v = r.get("auc")
        return float(v) if v is not None and math.isfinite(float(v)) else -1.0

    best = max(rows, key=key)
    text = (f"{n_q} queries, {n_rev} with a revisit: {best['method']} ranks best by PR-AUC "
            f"({fmt(best.get('auc'))}, Recall@1 {fmt(best.get('recall_at_1'))}, ROC {fmt(best.get('roc'))}).")
    if n_rev == 0:
        text += " No query has a revisit, so precision and recall are undefined (n/a)."
    elif n_q is not None and n_rev == n_q:
        text += " Every query has a revisit, so the ROC-AUC is undefined (n/a)."
    return text


def write_pr_report(run_dir: str | Path, title: str, rows: Sequence[dict[str, Any]], config: Any = None,
                    sweep_rows: Sequence[dict[str, Any]] = ()) -> Path:
    """``report.html`` of a ``pr-eval`` run folder."""
    run_dir = Path(run_dir)
    tables = [{"title": "Place recognition", "header": [h for _, h in PR_COLUMNS],
               "rows": [[fmt(r.get(k)) if k != "method" else r.get(k) for k, _ in PR_COLUMNS] for r in rows]}]
    if sweep_rows:
        cols = [("parameter", "Parameter"), ("value", "Value"), ("method", "Method"), ("auc", "AUC"),
                ("f1", "F1"), ("roc", "ROC"), ("recall_at_1", "Recall@1")]
        tables.append({"title": "Ablation", "header": [h for _, h in cols],
                       "rows": [[fmt(r.get(k)) if k in ("auc", "f1", "roc", "recall_at_1") else str(r.get(k))
                                 for k, _ in cols] for r in sweep_rows]})
    figures = [run_dir / "pr_curve.png", run_dir / "roc_curve.png", *sorted(run_dir.glob("xpress_frame_*.png"))]
    return render_report(run_dir / "report.html", title, pr_verdict(rows), tables, figures,
                         config_text=_config_text(config))


BATCH_COLUMNS = [("frames", "frames", 0), ("loops_accepted", "loops", 0), ("candidates", "candidates", 0),
                 ("wrong_loops", "wrong loops", 0),
                 ("loop_recall_pct", "loop recall (%)", 1), ("ate_odometry_m", "ATE odometry (m)", 2),
                 ("ate_loop_closed_m", "ATE loop-closed (m)", 2), ("ate_reduction_pct", "ATE reduction (%)", 1)]


def write_batch_report(batch_dir: str | Path, rows: Sequence[dict[str, Any]], title: str = "batch") -> Path:
    """``report.html`` of a batch folder: one row per sequence (its status, headline numbers and a link to
    its own report.html, relative to the batch folder), the failures with their error."""
    batch_dir = Path(batch_dir)
    table_rows = []
    for r in rows:
        run_dir = r.get("run_dir")
        report = Path(run_dir) / "report.html" if run_dir else None
        name: Any = r.get("sequence", "?")
        if report is not None and report.is_file():
            name = {"text": name, "href": Path(os.path.relpath(report, batch_dir)).as_posix()}
        cells = [name, r.get("status", "")]
        for key, _, digits in BATCH_COLUMNS:
            v = r.get(key)
            cells.append("" if r.get("status") != "ok" else fmt(v, digits) if v is not None else NOT_AVAILABLE)
        cells.append(r.get("error", "") or "")
        table_rows.append(cells)
    status = Counter(r.get("status") for r in rows)
    n_ok, n_skipped = status["ok"], status["skipped"]
    n_not_ok = len(rows) - n_ok - n_skipped
    verdict = f"{n_ok} of {len(rows) - n_skipped} sequences ran" + (
        f"; {n_not_ok} failed (see the error column)" if n_not_ok else "") + (
        f"; {counted(n_skipped, 'folder')} skipped, not a sequence" if n_skipped else "") + "."
    tables = [{"title": "Sequences", "header": ["sequence", "status", *[h for _, h, _ in BATCH_COLUMNS], "error"],
               "rows": table_rows}]
    return render_report(batch_dir / "report.html", title, verdict, tables)
