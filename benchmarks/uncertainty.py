"""Honest uncertainty? The loops' registration covariances and the poses' marginal covariances against
the simulator's truth.

Each sequence folder (with ground truth: a simulated one) is run through the full pipeline with the
default config (or ``--config``); its run folder goes under ``--out``. Two tables are printed:

* **loops** (the calibration of ``verification.LOOP_COVARIANCE_SCALE``): for the loops in the graph, right
  and wrong (10 m / 2 deg) apart, the squared Mahalanobis distance (3 dof) of each loop's true pose error
  under its covariance: median, share within 3 sigma, and ``scale`` = median / 2.37 (the chi-square
  median), the factor the covariances are too small by (1 = honest). The scale that would make the
  right loops' median honest is printed as ``LOOP_COVARIANCE_SCALE`` x their ``scale``.
* **poses** (``optimized_covariance.csv``): each optimised position against the truth expressed in the
  odometry frame by the first pose: the share within the 3-sigma ellipse (target >= 90 %), the median
  squared Mahalanobis distance (2 dof; target >= 0.2, honest 1.39) and its ``scale`` (over 1.39: the
  factor the poses' covariances are too small by), the median predicted sigma and the median true
  error.

    PYTHONPATH=. .venv/bin/python benchmarks/uncertainty.py data/single_island data/complex_island \
        <demo sequence> [--out results/uncertainty] [--config YAML]

(The demo's sequence is the one ``xpress-slam demo`` simulates into its cache folder.)
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np
from machine import describe_machine as machine


def _f(v: float, digits: int = 2) -> str:
    return "-" if v is None or v != v else f"{v:.{digits}f}"


def measure(folder: Path, out: Path, config_path: Path | None) -> dict:
    """One pipeline run of ``folder``: its loop and pose honesty (``evaluation.uncertainty``)."""
    import xpress_slam
    from xpress_slam.evaluation.uncertainty import loop_honesty, pose_honesty

    config = xpress_slam.load_config(config_path)
    sequence = xpress_slam.open_sequence(folder)
    result = xpress_slam.SlamPipeline(config).run(sequence)
    run_dir = xpress_slam.write_slam_run(out, result, config)
    truth = result.ground_truth.se2()
    row = {"sequence": folder.name, "frames": result.n_frames, "run": run_dir,
           "ate_odometry_m": result.metrics_odometry.ate_rmse_m if result.metrics_odometry else float("nan"),
           "ate_optimized_m": result.metrics_optimized.ate_rmse_m if result.metrics_optimized else float("nan")}
    loops = [lp for lp in result.loops if lp.covariance is not None]
    for name, keep in (("right", False), ("wrong", True)):
        sel = [lp for lp in loops if bool(result.candidates[lp.candidate].wrong) == keep]
        row[name + "_loops"] = (np.array([lp.relative for lp in sel]).reshape(-1, 3, 3),
                                np.array([lp.covariance for lp in sel]).reshape(-1, 3, 3),
                                truth[[lp.i for lp in sel]].reshape(-1, 3, 3),
                                truth[[lp.j for lp in sel]].reshape(-1, 3, 3))
        row[name] = loop_honesty(*row[name + "_loops"])
    cov = result.optimization.covariances
    row["poses"] = pose_honesty(result.optimization.poses, cov, truth) if cov is not None else None
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequences", nargs="+", type=Path, help="Sequence folders with ground truth.")
    ap.add_argument("--out", type=Path, default=Path("results/uncertainty"))
    ap.add_argument("--config", type=Path, default=None)
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    from xpress_slam.backend.verification import LOOP_COVARIANCE_SCALE
    from xpress_slam.evaluation.uncertainty import loop_honesty

    print(f"machine: {machine()}")
    rows = [measure(folder, args.out, args.config) for folder in args.sequences]
    print(f"\nloops in the graph (LOOP_COVARIANCE_SCALE = {LOOP_COVARIANCE_SCALE:g}); Mahalanobis^2 of 3 dof\n")
    print("| sequence | right loops | median d^2 | within 3 sigma | scale | median sigma (m) | median error (m) "
          "| wrong loops | their median d^2 | suggested LOOP_COVARIANCE_SCALE |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ok, bad = r["right"], r["wrong"]
        print(f"| {r['sequence']} | {ok.n} | {_f(ok.median_mahalanobis2)} | {_f(100 * ok.inside_3sigma, 1)} % "
              f"| {_f(ok.scale)} | {_f(ok.median_sigma_m)} | {_f(ok.median_error_m)} | {bad.n} "
              f"| {_f(bad.median_mahalanobis2)} | {_f(LOOP_COVARIANCE_SCALE * ok.scale, 1)} |")
    if len(rows) > 1:
        ok = loop_honesty(*(np.concatenate([r["right_loops"][k] for r in rows]) for k in range(4)))
        print(f"| all ({len(rows)} sequences) | {ok.n} | {_f(ok.median_mahalanobis2)} "
              f"| {_f(100 * ok.inside_3sigma, 1)} % | {_f(ok.scale)} | {_f(ok.median_sigma_m)} "
              f"| {_f(ok.median_error_m)} | | | {_f(LOOP_COVARIANCE_SCALE * ok.scale, 1)} |")
    print("\nposes (optimized_covariance.csv) against the truth in the odometry frame (first pose held)\n")
    print("| sequence | frames | ATE odometry / loop-closed (m) | within 3 sigma (target >= 90 %) "
          "| median d^2 (target >= 0.2) | scale | median sigma (m) | median error (m) | run folder |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        p = r["poses"]
        if p is None:
            print(f"| {r['sequence']} | {r['frames']} | no marginal covariances |")
            continue
        print(f"| {r['sequence']} | {r['frames']} | {_f(r['ate_odometry_m'])} / {_f(r['ate_optimized_m'])} "
              f"| {_f(100 * p.inside_3sigma, 1)} % | {_f(p.median_mahalanobis2)} | {_f(p.scale)} "
              f"| {_f(p.median_sigma_m)} | {_f(p.median_error_m)} | {r['run']} |")


if __name__ == "__main__":  # the loop-verification worker process imports this module again
    main()
