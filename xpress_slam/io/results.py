"""Writing a run's results into its run folder: trajectories (TUM + KITTI), GPS reference, metrics, config, plots.

Layout written by ``write_odometry_run`` (``<out>/<sequence>/odometry/<time>/``, see ``io.run_folder``)::

    odometry.tum, odometry.kitti, odometry_times.txt     the estimate in its own frame ('odom': first pose = origin)
    gps_reference.tum/.kitti/_times.txt                  GPS at the radar stamps, in the odom frame (Umeyama)
    odometry_enu.tum/.kitti/_times.txt                   the estimate aligned to ENU (Umeyama, no scale)
    gps_reference_enu.tum/.kitti/_times.txt              GPS at the radar stamps in local ENU metres
    ground_truth.tum/.kitti/_times.txt                   the simulator's true poses (local ENU), when the sequence has them
    tracks.geojson, tracks.gpx                           GPS, odometry (and truth) as WGS84 lat/lon tracks
    metrics.json                                         counts, timings, ATE (both alignments), drift
    config.yaml                                          the effective config
    trajectory.png, error_over_distance.png

The reference's yaw is its course over ground (GPS has no heading). TUM files hold every pose of
their trajectory (evo pairs TUM files by stamp); every KITTI file of a run holds the same frames, those
with a GPS position (and a true pose), listed in its ``_times.txt``, so any two KITTI files pair row by row. The SLAM pipeline calls the same
functions for its odometry / optimised trajectories (``write_trajectory``, ``write_evaluation``).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config import save_config
from ..config_base import Section
from ..types import Sequence, Trajectory
from .run_folder import RunFolder, output_errors
from .tables import write_json
from .trajectory_files import write_kitti, write_tum

if TYPE_CHECKING:
    from ..evaluation.trajectory import TrajectoryMetrics
    from ..odometry import OdometryResult


def write_trajectory(run_dir: str | Path, name: str, traj: Trajectory,
                     kitti_stamps: np.ndarray | None = None) -> dict[str, Path]:
    """``<name>.tum``, ``<name>.kitti`` and ``<name>_times.txt`` (KITTI's side file of seconds).

    The TUM file holds every pose (evo associates TUM files by stamp). KITTI rows carry no stamp, so
    the KITTI file holds only the poses at ``kitti_stamps`` when given: every KITTI file of a run is
    written with the same stamps (the frames that have every reference pose), row k of each is the
    same frame, and ``evo_ape kitti`` can pair any two of them.
    """
    run_dir = Path(run_dir)
    tum = write_tum(run_dir / f"{name}.tum", traj)
    rows = traj if kitti_stamps is None else traj.subset(np.flatnonzero(np.isin(traj.stamps_ns, kitti_stamps)))
    kitti = write_kitti(run_dir / f"{name}.kitti", rows, run_dir / f"{name}_times.txt")
    return {"tum": tum, "kitti": kitti, "times": run_dir / f"{name}_times.txt"}


def common_stamps(*trajectories: Trajectory | None) -> np.ndarray:
    """Stamps present in every given trajectory (None entries ignored), sorted: the KITTI rows of a run."""
    present = [np.asarray(t.stamps_ns, np.int64) for t in trajectories if t is not None]
    if not present:
        return np.zeros(0, np.int64)
    out = present[0]
    for s in present[1:]:
        out = np.intersect1d(out, s)
    return out


def write_effective_config(run_dir: str | Path, config: Section) -> Path:
    return save_config(config, Path(run_dir) / "config.yaml")


def write_evaluation(run_dir: str | Path, metrics: dict[str, Any], title: str = "",
                     ground_truth: Trajectory | None = None,
                     kitti_stamps: np.ndarray | None = None) -> dict[str, Path]:
    """For ``{name: TrajectoryMetrics}`` against the same GPS: ``<name>_enu`` aligned estimates, the
    ENU GPS reference (of the first entry), ``trajectory.png`` and ``error_over_distance.png``."""
    from ..plotting.trajectory import plot_error_over_distance, plot_trajectories

    run_dir = Path(run_dir)
    paths: dict[str, Path] = {}
    if not metrics:
        return paths
    first = next(iter(metrics.values()))
    paths["gps_reference_enu"] = write_trajectory(run_dir, "gps_reference_enu", first.reference, kitti_stamps)["tum"]
    for name, m in metrics.items():
        paths[f"{name}_enu"] = write_trajectory(run_dir, f"{name}_enu", m.aligned, kitti_stamps)["tum"]
    estimates = {f"{name} ({m.alignment})": m.aligned for name, m in metrics.items()}
    if ground_truth is not None:
        estimates = {"ground truth": ground_truth, **estimates}
    paths["trajectory_png"] = plot_trajectories(run_dir / "trajectory.png", first.reference, estimates, title)
    series = {f"{name} ({m.alignment})": (m.distance_m, m.errors_m) for name, m in metrics.items()}
    paths["error_png"] = plot_error_over_distance(run_dir / "error_over_distance.png", series, title)
    return paths


def write_odometry_run(out_root: str | Path, sequence: Sequence, result: OdometryResult, config: Section,
                       metrics: TrajectoryMetrics | None = None, ground_truth_metrics: TrajectoryMetrics | None = None,
                       origin: tuple[float, float] | None = None, folder: RunFolder | None = None) -> Path:
    """Write an odometry run (``OdometryResult`` + optional ``TrajectoryMetrics``) into ``folder`` (default:
    a new run folder under ``out_root/<sequence>/odometry/``), staged and renamed in together; ``latest`` moves
    unless the run was interrupted."""
    from .geo import write_tracks

    folder = folder or RunFolder.create(out_root, sequence.name, "odometry")
    with output_errors(folder.path):  # an OS error without a file name names the run folder
        run_dir = folder.staging
        truth = ground_truth_metrics.reference if ground_truth_metrics is not None else None
        kitti = common_stamps(result.trajectory, metrics.reference if metrics is not None else None, truth)
        files: dict[str, Any] = {"odometry": write_trajectory(run_dir, "odometry", result.trajectory, kitti)["tum"]}
        if metrics is not None:
            files["gps_reference"] = write_trajectory(run_dir, "gps_reference",
                                                      metrics.reference_in_estimate_frame(), kitti)["tum"]
            files.update(write_evaluation(run_dir, {"odometry": metrics}, title=f"{sequence.name}: radar odometry",
                                          ground_truth=truth, kitti_stamps=kitti))
            tracks = {"GPS": metrics.reference, "odometry": metrics.aligned}
            if truth is not None:
                tracks["ground truth"] = truth
            files.update({f"tracks_{k}": v for k, v in write_tracks(run_dir, tracks, origin).items()})
        if truth is not None:
            files["ground_truth"] = write_trajectory(run_dir, "ground_truth", truth, kitti)["tum"]
        files["config"] = write_effective_config(run_dir, config)
        data: dict[str, Any] = {"sequence": sequence.name, "n_frames": len(result.trajectory),
                                "interrupted": bool(getattr(result, "interrupted", False)),
                                "geodetic_origin": list(origin) if origin is not None else None,
                                "odometry": result.summary(),
                                "timing": getattr(sequence, "metadata", {}).get("timing"),
                                "evaluation": {}, "files": {k: Path(v).name for k, v in files.items()}}
        if metrics is not None:
            data["evaluation"]["gps"] = metrics.to_dict()
        if ground_truth_metrics is not None:
            data["evaluation"]["ground_truth"] = ground_truth_metrics.to_dict()
        write_json(run_dir / "metrics.json", data)
        from .report import write_odometry_report

        write_odometry_report(run_dir, sequence.name, data["odometry"], metrics, ground_truth_metrics, config,
                              data["timing"], interrupted=data["interrupted"])
    return folder.commit(move_latest=not data["interrupted"])
