"""The run folder of a SLAM run (``<out>/<sequence>/run/<time>/`` plus ``latest``, never overwritten)::

    odometry.tum/.kitti/_times.txt        odometry-only poses (frame 'odom': first pose = origin); TUM: every
                                          frame; KITTI: the frames with every reference pose (same rows in
                                          every .kitti of the folder, stamps in _times.txt)
    optimized.tum/.kitti/_times.txt       loop-closed poses, same frame
    optimized_covariance.csv              per loop-closed pose its marginal covariance in that frame (first pose
                                          held): stamp_ns,xx,xy,yy,xt,yt,tt (m^2, m rad, rad^2)
    gps_reference.tum/.kitti/_times.txt   GPS at the radar stamps carried into that frame (Umeyama of the
                                          loop-closed trajectory); yaw = course over ground
    odometry_enu.tum, optimized_enu.tum,  each estimate aligned to local ENU (its own headline alignment),
    gps_reference_enu.tum                 and the GPS in ENU
    ground_truth.tum/.kitti/_times.txt    true poses in ENU, when the sequence has them (simulator)
    tracks.geojson, tracks.gpx            GPS, odometry, loop-closed (and truth) as WGS84 lat/lon tracks;
                                          the loop-closed one's GeoJSON with a sigma_m per point
    map.ply, map.png, map.tif             the radar map: keyframe points placed by the loop-closed poses
                                          (PLY, an image with the track and its 3-sigma ellipses, a GeoTIFF in
                                          the local projection)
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

Each session of a multi-session map gets the same files but graph.g2o in its sub-folder, in the map's
frame (``write_slam_files`` with the poses ``MultiSessionResult.run_poses`` gives; ``io.multisession_results``).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TYPE_CHECKING, Iterable

import numpy as np

from ..covariance import covariance_to_world, position_sigma_m
from .results import common_stamps, write_effective_config, write_trajectory
from .run_folder import RunFolder, output_errors
from .tables import csv_cell, write_json

if TYPE_CHECKING:
    from ..backend.loop_closure import MatchCandidate
    from ..backend.pose_graph import PoseGraph
    from ..config import XpressSlamConfig
    from ..pipeline import RunPoses, SlamResult
    from ..types import Trajectory

LOOP_FIELDS = ["query_frame", "match_frame", "query_stamp_ns", "match_stamp_ns", "rank", "source", "descriptor_score",
               "decision", "gate", "reason", "hypothesis", "inlier_ratio", "rmse_m", "yaw_guess_deg", "yaw_peak_ratio",
               "constraint_ratio", "rel_x_m", "rel_y_m", "rel_yaw_deg",
               "correction_m", "correction_deg", "allowed_correction_m",
               "travelled_m", "n_query_points", "n_match_points", "verify_ms", "true_distance_m",
               "true_error_m", "true_error_deg", "wrong", "sigma_m", "sigma_yaw_deg"]
POSE_COVARIANCE_FIELDS = ["stamp_ns", "xx", "xy", "yy", "xt", "yt", "tt"]


def write_loops_csv(path: str | Path, candidates: Iterable[MatchCandidate]) -> Path:
    """loops.csv: one row per ``LoopCandidate`` (``to_row()``), header ``LOOP_FIELDS``."""
    path = Path(path)
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=LOOP_FIELDS)
        w.writeheader()
        for c in candidates:
            row = c.to_row()
            w.writerow({k: csv_cell(row.get(k)) for k in LOOP_FIELDS})
    return path


def write_g2o(path: str | Path, graph: PoseGraph, poses: np.ndarray | None = None) -> Path:
    """The pose graph as a g2o file (``PoseGraph.to_g2o``), vertices at ``poses`` if given."""
    path = Path(path)
    path.write_text(graph.to_g2o(poses))
    return path


def write_slam_run(out_root: str | Path, result: SlamResult, config: XpressSlamConfig, folder: RunFolder | None = None) -> Path:
    """Write a ``SlamResult`` into ``folder`` (default: a new run folder under ``out_root/<sequence>/run/``);
    the files are staged and renamed in together, then ``latest`` moves (not for an interrupted run: ``latest``
    names complete runs). Returns the run folder.

    Steps: the run's files in its own frame (``write_slam_files``); metrics.json; report.html last (it
    embeds the figures and lists the files).
    """
    from .report import write_slam_report

    folder = folder or RunFolder.create(out_root, result.sequence_name, "run")
    with output_errors(folder.path):  # an OS error without a file name names the run folder
        run_dir = folder.staging
        files = write_slam_files(run_dir, result, result.run_poses(), config,
                                 covariances=result.optimization.covariances)
        data = result.summary()
        data["files"] = {k: Path(v).name for k, v in files.items()}
        write_json(run_dir / "metrics.json", data)
        write_slam_report(run_dir, result, config)
    return folder.commit(move_latest=not result.interrupted)


def write_slam_files(run_dir: Path, result: SlamResult, poses: RunPoses, config: XpressSlamConfig,
                     graph: bool = True, covariances: np.ndarray | None = None) -> dict[str, Path]:
    """Every file of a SLAM run folder but metrics.json and report.html, the trajectories as ``poses``
    (a ``RunPoses``) gives them: a run alone in its own frame, or a session of a multi-session map in the
    common frame (``graph=False``: the map's one graph.g2o is written beside the sessions).
    ``covariances``: the marginal covariances of ``poses.optimized`` (local coordinates, from the graph
    that made them), for optimized_covariance.csv, the tracks' ``sigma_m`` and the map's ellipses.

    Steps: poses (TUM all frames, KITTI on the frames every reference has), loops.csv, graph.g2o,
    config; in ENU the ENU copies, the plots and the tracks as GeoJSON/GPX; the map files. Returns the
    files by name, in the order written.
    """
    truth = result.ground_truth
    kitti = common_stamps(poses.odometry, poses.reference, truth)
    files: dict[str, Path] = {}
    files["odometry"] = write_trajectory(run_dir, "odometry", poses.odometry, kitti)["tum"]
    files["optimized"] = write_trajectory(run_dir, "optimized", poses.optimized, kitti)["tum"]
    if truth is not None:
        files["ground_truth"] = write_trajectory(run_dir, "ground_truth", truth, kitti)["tum"]
    files["loops"] = write_loops_csv(run_dir / "loops.csv", result.candidates)
    if graph:
        files["graph"] = write_g2o(run_dir / "graph.g2o", result.graph, result.optimization.poses)
    files["config"] = write_effective_config(run_dir, config)
    covariances = _pose_covariances(covariances, len(poses.optimized))
    if covariances is not None:
        files["optimized_covariance"] = write_pose_covariances(run_dir / "optimized_covariance.csv",
                                                               poses.optimized, covariances)

    map_track = _write_figures_and_tracks(run_dir, result, poses, kitti, files, covariances)
    origin = poses.geodetic_origin if poses.optimized_enu is not None else None
    files.update(write_map_files(run_dir, result, map_track.se2(), map_track, origin, covariances))
    return files


def _pose_covariances(covariances: np.ndarray | None, n: int) -> np.ndarray | None:
    """The covariances of the first ``n`` poses (an interrupted run's graph holds a few more), if given."""
    return None if covariances is None or len(covariances) < n else np.asarray(covariances)[:n]


def write_pose_covariances(path: str | Path, trajectory: Trajectory, covariances: np.ndarray) -> Path:
    """optimized_covariance.csv: per pose of ``trajectory`` its covariance (``covariances``, (N, 3, 3) in
    the poses' local coordinates) in the trajectory's frame, header ``POSE_COVARIANCE_FIELDS``: m^2 (xx,
    xy, yy), m rad (xt, yt), rad^2 (tt)."""
    world = covariance_to_world(covariances, trajectory.se2())
    path = Path(path)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(POSE_COVARIANCE_FIELDS)
        for stamp, c in zip(trajectory.stamps_ns, world):
            w.writerow([int(stamp)] + [f"{c[a, b]:.9g}" for a, b in ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))])
    return path


def read_pose_covariances(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(stamps_ns (N,), covariances (N, 3, 3) in the file's frame) of an optimized_covariance.csv;
    ValueError naming the file and line when a row is not one."""
    path = Path(path)
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows or rows[0] != POSE_COVARIANCE_FIELDS:
        raise ValueError(f"{path}:1: header must be {','.join(POSE_COVARIANCE_FIELDS)}")
    stamps, covs = [], []
    for line, row in enumerate(rows[1:], start=2):
        try:
            stamp, xx, xy, yy, xt, yt, tt = int(row[0]), *(float(v) for v in row[1:])
        except ValueError:
            raise ValueError(f"{path}:{line}: expected an integer stamp and 6 numbers, got {row}") from None
        stamps.append(stamp)
        covs.append([[xx, xy, xt], [xy, yy, yt], [xt, yt, tt]])
    return np.array(stamps, np.int64), np.array(covs, float).reshape(-1, 3, 3)


def _write_figures_and_tracks(run_dir: Path, result: SlamResult, poses: RunPoses, kitti: np.ndarray,
                              files: dict[str, Path], covariances: np.ndarray | None = None) -> Trajectory:
    """The plots and, in ENU, the ENU poses and the tracks (GeoJSON, GPX; the loop-closed one with each
    pose's ``sigma_m`` from ``covariances``), named into ``files``; returns the loop-closed track the map
    is placed by (in ENU when the frame is tied to the earth)."""
    from ..plotting.slam import plot_loop_candidates, plot_slam_trajectories
    from ..plotting.trajectory import plot_error_over_distance
    from .geo import write_tracks

    truth, ref = result.ground_truth, poses.reference
    edges = [(lp.i, lp.j) for lp in result.loops]
    pairs = np.array([(c.query_frame, c.match_frame) for c in result.candidates], int).reshape(-1, 2)
    decisions = result.decisions()
    title = f"{result.sequence_name}"
    odo_enu, opt_enu = poses.odometry_enu, poses.optimized_enu
    if opt_enu is None:
        files["trajectories_png"] = plot_slam_trajectories(run_dir / "trajectories.png", None, poses.odometry,
                                                           poses.optimized, edges, f"{title} ({poses.alignment})")
        files["candidates_png"] = plot_loop_candidates(run_dir / "loop_candidates.png", poses.optimized, pairs,
                                                       decisions, None, f"{title}: loop candidates")
        return poses.optimized
    if ref is not None:
        files["gps_reference"] = write_trajectory(run_dir, "gps_reference", poses.reference_in_frame, kitti)["tum"]
        files["gps_reference_enu"] = write_trajectory(run_dir, "gps_reference_enu", ref, kitti)["tum"]
    files["odometry_enu"] = write_trajectory(run_dir, "odometry_enu", odo_enu, kitti)["tum"]
    files["optimized_enu"] = write_trajectory(run_dir, "optimized_enu", opt_enu, kitti)["tum"]
    ate = poses.ate_m
    files["trajectories_png"] = plot_slam_trajectories(
        run_dir / "trajectories.png", ref, odo_enu, opt_enu, edges,
        f"{title}: ATE {ate['odometry']:.1f} m -> {ate['loop-closed']:.1f} m ({poses.alignment})" if ate else
        f"{title} ({poses.alignment})")
    if poses.errors_m:
        files["error_png"] = plot_error_over_distance(run_dir / "error_over_distance.png", poses.errors_m, title)
    files["candidates_png"] = plot_loop_candidates(run_dir / "loop_candidates.png", opt_enu, pairs, decisions,
                                                   ref, f"{title}: loop candidates")
    tracks = {"GPS": ref, "odometry": odo_enu, "loop-closed": opt_enu}
    if truth is not None:
        tracks["ground truth"] = truth
    tracks = {k: v for k, v in tracks.items() if v is not None}
    sigmas = None if covariances is None else {"loop-closed": position_sigma_m(covariances)}
    files.update({f"tracks_{k}": v for k, v in write_tracks(run_dir, tracks, poses.geodetic_origin,
                                                             sigmas_m=sigmas).items()})
    return opt_enu


def write_map_files(run_dir: Path, result: SlamResult, poses: np.ndarray, track: Trajectory,
                    origin: tuple[float, float] | None, covariances: np.ndarray | None = None) -> dict[str, Path]:
    """``map.ply`` (the keyframes' points placed by the loop-closed poses), ``map.png`` (with the 3-sigma
    ellipses of ``covariances``, the poses' in their local coordinates) and, in a georeferenced frame
    (GPS), ``map.tif``. The cell size is the radar's pixel size."""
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
                               "east" if enu else "x",
                               None if covariances is None else covariance_to_world(covariances, poses)[:, :2, :2])}
    if enu:
        out["map_tif"] = write_geotiff(run_dir / "map.tif", points, origin, cell)
    return out
