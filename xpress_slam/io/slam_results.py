"""The run folder of a SLAM run (``<out>/<sequence>/run/<time>/`` plus ``latest``, never overwritten)::

    odometry.tum/.kitti/_times.txt        odometry-only poses (frame 'odom': first pose = origin); TUM: every
                                          frame; KITTI: the frames with every reference pose (same rows in
                                          every .kitti of the folder, stamps in _times.txt)
    optimized.tum/.kitti/_times.txt       loop-closed poses, same frame
    gps_reference.tum/.kitti/_times.txt   GPS at the radar stamps carried into that frame (Umeyama of the
                                          loop-closed trajectory); yaw = course over ground
    odometry_enu.tum, optimized_enu.tum,  each estimate aligned to local ENU (its own headline alignment),
    gps_reference_enu.tum                 and the GPS in ENU
    ground_truth.tum/.kitti/_times.txt    true poses in ENU, when the sequence has them (simulator)
    tracks.geojson, tracks.gpx            GPS, odometry, loop-closed (and truth) as WGS84 lat/lon tracks
    map.ply, map.png, map.tif             the radar map: keyframe points placed by the loop-closed poses
                                          (PLY, an image with the track, a GeoTIFF in the local projection)
    report.html                           one page: verdict, summary, figures, loop decisions, config
    loops.csv                             every loop candidate: scores, decision, the gate that decided it,
                                          reason; with ground truth its pose error and whether it is wrong
    graph.g2o                             the pose graph (VERTEX_SE2 at the optimised poses, EDGE_SE2)
    metrics.json                          ATE / relative error (drift) of both, ATE reduction %, counts, loops
                                          per gate, the loop evaluation (wrong, errors, recall), timings
    config.yaml                           the effective config
    trajectories.png                      GPS, odometry, loop-closed, with the accepted loop edges
    error_over_distance.png               position error over distance travelled, both trajectories
    loop_candidates.png                   the candidates on the map coloured by decision (accepted, wrong,
                                          rejected per gate)
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from .results import (common_stamps, reference_in_estimate_frame, write_effective_config, write_json,
                      write_trajectory)
from .run_folder import RunFolder
from .tables import csv_cell

LOOP_FIELDS = ["query_frame", "match_frame", "query_stamp_ns", "match_stamp_ns", "rank", "source", "descriptor_score",
               "decision", "gate", "reason", "hypothesis", "inlier_ratio", "rmse_m", "yaw_guess_deg", "yaw_peak_ratio",
               "constraint_ratio", "rel_x_m", "rel_y_m", "rel_yaw_deg",
               "correction_m", "correction_deg", "allowed_correction_m",
               "travelled_m", "n_query_points", "n_match_points", "verify_ms", "true_distance_m",
               "true_error_m", "true_error_deg", "wrong"]


def write_loops_csv(path: str | Path, candidates: Iterable[Any]) -> Path:
    """loops.csv: one row per ``LoopCandidate`` (``to_row()``), header ``LOOP_FIELDS``."""
    path = Path(path)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=LOOP_FIELDS)
        w.writeheader()
        for c in candidates:
            row = c.to_row()
            w.writerow({k: csv_cell(row.get(k)) for k in LOOP_FIELDS})
    return path


def write_g2o(path: str | Path, graph: Any, poses: np.ndarray | None = None) -> Path:
    """The pose graph as a g2o file (``PoseGraph.to_g2o``), vertices at ``poses`` if given."""
    path = Path(path)
    path.write_text(graph.to_g2o(poses))
    return path


def write_slam_run(out_root: str | Path, result: Any, config: Any, folder: RunFolder | None = None) -> Path:
    """Write a ``SlamResult`` into ``folder`` (default: a new run folder under ``out_root/<sequence>/run/``);
    the files are staged and renamed in together, then ``latest`` moves. Returns the run folder.

    Steps: poses (TUM all frames, KITTI on the frames every reference has), loops.csv, graph.g2o,
    config; with GPS the ENU copies, the plots and the tracks as GeoJSON/GPX; the map files;
    metrics.json; report.html last (it embeds the figures and lists the files).
    """
    from ..plotting.slam import plot_loop_candidates, plot_slam_trajectories
    from ..plotting.trajectory import plot_error_over_distance
    from .geo import write_tracks
    from .report import write_slam_report

    folder = folder or RunFolder.create(out_root, result.sequence_name, "run")
    run_dir = folder.staging
    mo, mc = result.metrics_odometry, result.metrics_optimized
    truth = result.ground_truth
    kitti = common_stamps(result.odometry, mc.reference if mc is not None else None, truth)
    files: dict[str, Path] = {}
    files["odometry"] = write_trajectory(run_dir, "odometry", result.odometry, kitti)["tum"]
    files["optimized"] = write_trajectory(run_dir, "optimized", result.optimized, kitti)["tum"]
    if truth is not None:
        files["ground_truth"] = write_trajectory(run_dir, "ground_truth", truth, kitti)["tum"]
    files["loops"] = write_loops_csv(run_dir / "loops.csv", result.candidates)
    files["graph"] = write_g2o(run_dir / "graph.g2o", result.graph, result.optimization.poses)
    files["config"] = write_effective_config(run_dir, config)

    edges = [(lp.i, lp.j) for lp in result.loops]
    pairs = np.array([(c.query_frame, c.match_frame) for c in result.candidates], int).reshape(-1, 2)
    decisions = result.decisions()
    title = f"{result.sequence_name}"
    if mo is not None and mc is not None:
        files["gps_reference"] = write_trajectory(run_dir, "gps_reference", reference_in_estimate_frame(mc),
                                                  kitti)["tum"]
        files["gps_reference_enu"] = write_trajectory(run_dir, "gps_reference_enu", mc.reference, kitti)["tum"]
        _, odo_enu, opt_enu = result.aligned_trajectories()
        files["odometry_enu"] = write_trajectory(run_dir, "odometry_enu", odo_enu, kitti)["tum"]
        files["optimized_enu"] = write_trajectory(run_dir, "optimized_enu", opt_enu, kitti)["tum"]
        files["trajectories_png"] = plot_slam_trajectories(
            run_dir / "trajectories.png", mc.reference, odo_enu, opt_enu, edges,
            f"{title}: ATE {mo.ate_rmse_m:.1f} m -> {mc.ate_rmse_m:.1f} m ({mc.alignment})")
        files["error_png"] = plot_error_over_distance(
            run_dir / "error_over_distance.png",
            {"odometry": (mo.distance_m, mo.errors_m), "loop-closed": (mc.distance_m, mc.errors_m)}, title)
        files["candidates_png"] = plot_loop_candidates(run_dir / "loop_candidates.png", opt_enu, pairs, decisions,
                                                       mc.reference, f"{title}: loop candidates")
        tracks = {"GPS": mc.reference, "odometry": odo_enu, "loop-closed": opt_enu}
        if truth is not None:
            tracks["ground truth"] = truth
        files.update({f"tracks_{k}": v for k, v in write_tracks(run_dir, tracks, result.geodetic_origin).items()})
        map_poses, map_track, map_origin = opt_enu.se2(), opt_enu, result.geodetic_origin
    else:
        files["trajectories_png"] = plot_slam_trajectories(run_dir / "trajectories.png", None, result.odometry,
                                                           result.optimized, edges, f"{title} (no GPS)")
        files["candidates_png"] = plot_loop_candidates(run_dir / "loop_candidates.png", result.optimized, pairs,
                                                       decisions, None, f"{title}: loop candidates")
        map_poses, map_track, map_origin = result.optimized.se2(), result.optimized, None
    files.update(write_map_files(run_dir, result, map_poses, map_track, map_origin))
    data = result.summary()
    data["files"] = {k: Path(v).name for k, v in files.items()}
    write_json(run_dir / "metrics.json", data)
    write_slam_report(run_dir, result, config)
    return folder.commit()


def write_map_files(run_dir: Path, result: Any, poses: np.ndarray, track: Any,
                    origin: tuple[float, float] | None) -> dict[str, Path]:
    """``map.ply`` (the keyframes' points placed by the loop-closed poses), ``map.png`` and, in a
    georeferenced frame (GPS), ``map.tif``. The cell size is the radar's pixel size."""
    from ..plotting.map import plot_map
    from .map_files import assemble_map, write_geotiff, write_ply

    if not result.keyframe_points:
        return {}
    cell = result.map_resolution_m or 3.25
    points = assemble_map(result.keyframe_points, poses, cell)
    enu = origin is not None
    out = {"map_ply": write_ply(run_dir / "map.ply", points),
           "map_png": plot_map(run_dir / "map.png", points, {"loop-closed": track},
                               f"{result.sequence_name}: radar map ({'east-north' if enu else 'odometry frame'})",
                               "east" if enu else "x")}
    if enu:
        out["map_tif"] = write_geotiff(run_dir / "map.tif", points, origin, cell)
    return out
