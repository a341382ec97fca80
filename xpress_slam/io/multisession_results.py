"""The run folder of a multi-session run (``<out>/<A>+<B>+.../run/<time>/``) and of a relocalisation
(``<out>/<session>/localize/<time>/``)::

    <session>/                                  what a run alone writes (``slam_results.write_slam_files``:
                                                poses, ENU copies, tracks, map.ply/png/tif, loops.csv
                                                (within the session), the figures, config.yaml) but
                                                graph.g2o, and its metrics.json and report.html:
      placed (anchored) session                 optimized.* from the joint graph in the common frame
                                                ('map': the first session's odometry frame), odometry.*
                                                started at its first pose there, gps_reference.* carried
                                                into it; *_enu, tracks and map files in local ENU through
                                                the first session's alignment alone
      unanchored session                        all in its own frame ('odom:<name>', untouched); no ENU
      <session>/metrics.json                    its single-session summary plus 'multi_session': its row
                                                of the top-level 'sessions' (the same numbers)
    loops.csv                                   every inter-session candidate, with its two sessions
    graph.g2o                                   the joint pose graph (anchored sessions)
    metrics.json                                per-session rows (anchored, frame, ATE in the map, ...),
                                                inter-session figures, unanchored, single-session summaries
    sessions.png                                every session on one map, inter-session loops drawn
    map.npz                                     what relocalisation needs: the anchored sessions'
                                                keyframes (poses in the common frame, descriptors,
                                                polar images, local maps), the ENU alignment, origin
    config.yaml                                 the effective config
    report.html                                 the sessions table, the inter-session decisions by
                                                reason, sessions.png, the files, the config
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .report import write_multisession_report, write_slam_report
from .results import write_effective_config, write_trajectory
from .run_folder import RunFolder, output_errors
from .slam_results import write_g2o, write_slam_files
from .tables import counted, csv_cell, write_json

if TYPE_CHECKING:
    from ..config import XpressSlamConfig
    from ..multisession.core import MultiSessionResult, SessionKeyframes
    from ..multisession.localize import LocalizationResult
    from ..types import Trajectory

MAP_FILE = "map.npz"
INTER_LOOP_FIELDS = ["query_session", "match_session", "query_frame", "match_frame", "rank", "descriptor_score",
                     "decision", "gate", "reason", "inlier_ratio", "rmse_m", "rel_x_m", "rel_y_m", "rel_yaw_deg",
                     "true_error_m", "true_error_deg", "wrong"]


def write_rows_csv(path: Path, rows: list[dict[str, Any]], fields: list[str]) -> Path:
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for row in rows:
            w.writerow({k: csv_cell(row.get(k)) for k in fields})
    return path


def map_arrays(result: MultiSessionResult) -> dict[str, np.ndarray]:
    """The anchored sessions' keyframes as one keyframe set in the common frame (``map.npz``)."""
    from ..multisession.core import SessionKeyframes

    parts = []
    for k, kf in enumerate(result.keyframes):
        if not result.anchored[k]:
            continue
        t = result.trajectories[k]
        idx = np.searchsorted(t.stamps_ns, kf.stamps_ns)
        parts.append(SessionKeyframes(kf.name, kf.frames, kf.stamps_ns, t.se2()[idx], kf.keyframes, kf.descriptors,
                                      kf.true_poses))
    if any(p.true_poses is None for p in parts):
        for p in parts:
            p.true_poses = None
    arrays = [p.to_arrays() for p in parts]
    out: dict[str, np.ndarray] = {}
    for key in arrays[0]:
        if key == "point_offsets":
            continue
        out[key] = np.concatenate([a[key] for a in arrays])
    sizes = [len(a["points"]) for a in arrays]
    out["point_offsets"] = np.concatenate([[0]] + [a["point_offsets"][1:] + s for a, s in
                                                   zip(arrays, np.cumsum([0] + sizes[:-1]))]).astype(np.int64)
    out["session"] = np.concatenate([np.full(len(p), p.name) for p in parts])
    out["alignment_se2"] = result.alignment_se2 if result.alignment_se2 is not None else np.full((3, 3), np.nan)
    out["geodetic_origin"] = np.array(result.geodetic_origin if result.geodetic_origin else (np.nan, np.nan))
    return out


def read_map(run_dir: str | Path) -> tuple[SessionKeyframes, np.ndarray | None, tuple[float, float] | None]:
    """(map keyframes, common frame -> ENU 3x3 or None, geodetic origin or None) of a run folder."""
    from ..errors import XpressSlamError
    from ..multisession.core import SessionKeyframes

    path = Path(run_dir) / MAP_FILE
    if not path.is_file():
        raise XpressSlamError(f"{run_dir}: no {MAP_FILE} (not a multi-session run folder)")
    try:
        with np.load(path) as z:
            a = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise XpressSlamError(f"{path}: cannot read ({exc})") from None
    align = a.pop("alignment_se2")
    origin = a.pop("geodetic_origin")
    kf = SessionKeyframes.from_arrays("map", a)
    return (kf, None if not np.isfinite(align).all() else align,
            None if not np.isfinite(origin).all() else (float(origin[0]), float(origin[1])))


def write_session_folder(sub: Path, result: MultiSessionResult, k: int, summary: dict[str, Any],
                         config: XpressSlamConfig) -> Path:
    """Session ``k``'s sub-folder: what a run alone writes (``write_slam_files``, no graph.g2o), its poses as
    ``MultiSessionResult.run_poses`` gives them (their covariances the map's graph's marginals, the first
    session's first pose held; an unplaced session's its own); metrics.json = its single-session summary
    plus the ``multi_session`` entry (its row of the map's metrics.json, the same numbers); report.html
    last."""
    s = result.sessions[k]
    with output_errors(sub):
        sub.mkdir(exist_ok=True)
    offset, covariances = result.node_offsets[k], result.optimization.covariances
    if offset is None:  # not placed in the map: the session alone, in its own frame
        covariances = s.optimization.covariances
    elif covariances is not None:
        covariances = covariances[offset:offset + s.n_frames]
    files = write_slam_files(sub, s, result.run_poses(k), config, graph=False, covariances=covariances)
    data = dict(summary["per_session"][k])
    data["multi_session"] = {**summary["sessions"][k], "sessions": list(result.names),
                             "alignment": summary["alignment"]}
    data["files"] = {key: Path(v).name for key, v in files.items()}
    write_json(sub / "metrics.json", data)
    write_slam_report(sub, s, config, session=data["multi_session"])
    return sub


def write_multisession_run(out_root: str | Path, result: MultiSessionResult, config: XpressSlamConfig,
                           folder: RunFolder | None = None) -> Path:
    """Write a ``MultiSessionResult`` (see the module docstring); staged, then renamed in together."""
    from ..plotting.multisession import plot_sessions

    folder = folder or RunFolder.create(out_root, "+".join(result.names), "run")
    run_dir = folder.staging
    summary = result.summary()
    for k, s in enumerate(result.sessions):
        write_session_folder(run_dir / s.sequence_name, result, k, summary, config)
    enu = result.enu_trajectories()
    names = result.names
    write_rows_csv(run_dir / "loops.csv", [c.to_row(names) for c in result.candidates], INTER_LOOP_FIELDS)
    write_g2o(run_dir / "graph.g2o", result.graph, result.optimization.poses)
    write_effective_config(run_dir, config)
    shown = {n: (e if e is not None else t) for n, e, t in zip(names, enu, result.trajectories)
             if e is not None or t.frame == "map"}
    segs = []
    for c in result.accepted:
        tq = shown.get(names[c.query_session])
        tm = shown.get(names[c.match_session])
        if tq is not None and tm is not None:
            segs.append([tq.xy[c.query_frame], tm.xy[c.match_frame]])
    refs = dict(zip(names, result.reference)) if result.alignment_se2 is not None else None
    plot_sessions(run_dir / "sessions.png", shown, np.array(segs).reshape(-1, 2, 2), refs,
                  f"{len(names)} sessions, {len(result.accepted)} inter-session loops"
                  + (" (east-north)" if result.alignment_se2 is not None else " (first session's frame)"))
    if any(result.anchored):
        np.savez_compressed(run_dir / MAP_FILE, **map_arrays(result))
    write_json(run_dir / "metrics.json", summary)
    write_multisession_report(run_dir, result, config)
    return folder.commit()


def write_localization_run(out_root: str | Path, result: LocalizationResult, config: XpressSlamConfig, map_dir: Path,
                           enu: Trajectory | None, reference: Trajectory | None) -> Path:
    """A relocalisation: ``localized.tum`` (map frame), ``localized_enu.tum``, ``errors.csv`` (per
    frame: time, error), ``candidates.csv``, ``localization_error.png``, ``metrics.json``."""
    from ..plotting.multisession import plot_localization_error

    folder = RunFolder.create(out_root, result.name, "localize")
    run_dir = folder.staging
    write_trajectory(run_dir, "localized", result.trajectory)
    if enu is not None:
        write_trajectory(run_dir, "localized_enu", enu)
    if reference is not None:
        write_trajectory(run_dir, "gps_reference_enu", reference)
    write_rows_csv(run_dir / "candidates.csv", [c.to_row(["map", result.name]) for c in result.candidates],
                   INTER_LOOP_FIELDS)
    data = result.summary()
    data["map"] = str(map_dir)
    if result.errors_m is not None and len(result.trajectory):
        t0 = result.trajectory.stamps_ns[0] - int(result.first_fix_s * 1e9)
        time_s = (result.trajectory.stamps_ns - t0) * 1e-9
        write_rows_csv(run_dir / "errors.csv", [{"time_s": float(t), "error_m": float(e)}
                                                for t, e in zip(time_s, result.errors_m)], ["time_s", "error_m"])
        fixes = [time_s[f - result.first_fix_frame] for f in result.fixes if f >= result.first_fix_frame]
        plot_localization_error(run_dir / "localization_error.png", time_s, result.errors_m, np.array(fixes),
                                f"{result.name} in the map: first fix after "
                                f"{counted(result.first_fix_keyframe, 'keyframe')}")
    write_effective_config(run_dir, config)
    write_json(run_dir / "metrics.json", data)
    return folder.commit()
