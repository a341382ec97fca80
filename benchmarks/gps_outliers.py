"""Bad GPS does not judge: odometry ATE against a sequence's GPS when some fixes are wrong, against the clean
GPS (the reliability target of docs/reliability.md: within 1.2x the clean run's).

The scenario (default ``small_loop``, seed 0) is simulated into a temporary folder in the MOANA layout and the
odometry runs once with the default config. Its trajectory is then evaluated against ``gt_pose.csv`` as
simulated, and against copies with: one fix 5 km off (0.045 deg of latitude), three ``0,0`` no-fix rows, both,
and every 20th fix 300 m off. The fixes rejected are counted (``evaluation.gps_check``).

    .venv/bin/python benchmarks/gps_outliers.py [--scenario small_loop] [--sequence FOLDER]
"""

from __future__ import annotations

import argparse
import logging
import shutil
import tempfile
from pathlib import Path

from machine import describe_machine

FAR_DEG = 0.045  # ~5 km of latitude
NEAR_DEG = 0.0027  # ~300 m of latitude


def _corrupt(src: Path, dst: Path, far: tuple[int, ...] = (), zero: tuple[int, ...] = (), every: int = 0) -> None:
    """A copy of ``src`` whose gt_pose.csv rows (0-based) ``far`` are 5 km off, ``zero`` are 0,0, and every
    ``every``-th row is 300 m off."""
    shutil.copytree(src, dst)
    gt = dst / "gt_pose.csv"
    rows = [r.split(",") for r in gt.read_text().splitlines()]
    for k in far:
        rows[k][1] = repr(float(rows[k][1]) + FAR_DEG)
    for k in zero:
        rows[k][1] = rows[k][2] = "0"
    if every:
        for k in range(2, len(rows), every):  # (2, 22, ...: fixes the frames' stamps interpolate)
            rows[k][1] = repr(float(rows[k][1]) + NEAR_DEG)
    gt.write_text("".join(",".join(r) + "\n" for r in rows))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="small_loop")
    parser.add_argument("--sequence", type=Path, default=None, help="An existing MOANA-layout sequence folder.")
    args = parser.parse_args()
    logging.basicConfig(level=logging.ERROR)
    from xpress_slam.config import XpressSlamConfig
    from xpress_slam.datasets import open_sequence
    from xpress_slam.evaluation.trajectory import evaluate_trajectory
    from xpress_slam.odometry import run_odometry
    from xpress_slam.simulation import simulate_to_folder

    print(describe_machine())
    cfg = XpressSlamConfig()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base = args.sequence or Path(simulate_to_folder(args.scenario, tmp / args.scenario, seed=0))
        seq = open_sequence(base, cfg.dataset)
        est = run_odometry(seq, cfg).trajectory
        n = len(seq.gps)
        far = (102,)  # 102 s: between the frames' stamps, the frame at 102.5 s interpolates it
        cases = {"clean": {}, "one fix 5 km off": {"far": far}, "three 0,0 rows": {"zero": (30, 31, 32)},
                 "both": {"far": far, "zero": (30, 31, 32)}, "every 20th fix 300 m off": {"every": 20}}
        rows = []
        for name, how in cases.items():
            _corrupt(base, tmp / name.replace(" ", "_"), **how)
            s = open_sequence(tmp / name.replace(" ", "_"), cfg.dataset)
            m = evaluate_trajectory(est, s.gps, s.geodetic_origin, cfg.evaluation)
            rows.append((name, len(m.gps_rejected), m.ate_rmse_m))
    clean = rows[0][2]
    what = f"sequence {args.sequence.name}" if args.sequence is not None else f"scenario {args.scenario}, seed 0"
    print(f"\n{what}, default config, {n} GPS fixes; odometry ATE RMSE against the GPS (Umeyama)\n")
    print("| GPS | fixes rejected | ATE (m) | ratio to clean |")
    print("|---|---|---|---|")
    for name, rejected, ate in rows:
        print(f"| {name} | {rejected} | {ate:.2f} | {ate / clean:.3f} |")


if __name__ == "__main__":
    main()
