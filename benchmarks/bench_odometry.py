"""Odometry speed on 2048 x 2048 frames: point extraction, yaw prior, KISS-ICP, end to end, peak memory.

    .venv/bin/python benchmarks/bench_odometry.py [--scenario single_island] [--frames 60] [DATASET_DIR]

Frames come from the simulator (rendered in memory before timing) or from a sequence folder; all of
them are loaded before the clock starts, so only the odometry is timed. Everything runs on one core
(OpenCV, BLAS and KISS-ICP limited to one thread). Prints the median ms per frame of each stage,
frames per second end to end (from the median and from the total wall clock, and from the CPU time of
this process, which other processes on a shared machine do not inflate), the peak resident memory, and
the machine with its load average.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import resource  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from xpress_slam.config import load_config  # noqa: E402
from xpress_slam.odometry import RadarOdometry  # noqa: E402
from xpress_slam.radar.points import extract_points  # noqa: E402


from machine import describe_machine as machine  # noqa: E402


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def load_frames(args) -> tuple[list, str]:
    if args.dataset is not None:
        from xpress_slam.datasets.registry import open_sequence

        seq = open_sequence(args.dataset)
        n = min(args.frames, len(seq))
        return [seq[i] for i in range(n)], f"{seq.name} ({args.dataset})"
    from xpress_slam.simulation.scenarios import get_scenario
    from xpress_slam.simulation.simulator import simulate

    seq = simulate(get_scenario(args.scenario), seed=0, n_frames=args.frames)
    return [seq[i] for i in range(len(seq))], f"simulated {args.scenario}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", nargs="?", type=Path, default=None, help="sequence folder (default: simulate)")
    ap.add_argument("--scenario", default="single_island")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--config", type=Path, default=None)
    args = ap.parse_args()
    cv2.setNumThreads(1)
    cfg = load_config(args.config, {"odometry": {"max_threads": 1}})

    frames, source = load_frames(args)
    size = frames[0].image.shape[0]
    rss_frames = peak_rss_mb()

    # point extraction alone
    extract_ms = []
    for f in frames:
        t = time.perf_counter()
        pts = extract_points(f, cfg.points)
        extract_ms.append((time.perf_counter() - t) * 1e3)
    n_points = len(pts)

    # the whole odometry, frame by frame
    odo = RadarOdometry(cfg.odometry, cfg.points)
    stages: dict[str, list[float]] = {"points": [], "priors": [], "registration": [], "total": []}
    cpu_ms: list[float] = []
    t0 = time.perf_counter()
    for f in frames:
        c0 = time.process_time()
        step = odo.register_frame(f)
        cpu_ms.append((time.process_time() - c0) * 1e3)
        for k in stages:
            stages[k].append(step.timings_ms.get(k, 0.0))  # a bridged turn has only some stages
    wall = time.perf_counter() - t0

    med = {k: float(np.median(v[1:])) for k, v in stages.items()}  # the first frame only seeds the map
    print(f"odometry benchmark: {len(frames)} frames of {size} x {size} px, {source}")
    print(f"machine: {machine()}")
    print(f"{'stage':<34}{'median ms/frame':>16}")
    print(f"{'point extraction alone':<34}{np.median(extract_ms):>16.1f}   (last frame: {n_points} points)")
    print(f"{'odometry: points':<34}{med['points']:>16.1f}")
    print(f"{'odometry: image priors':<34}{med['priors']:>16.1f}")
    print(f"{'odometry: registration':<34}{med['registration']:>16.1f}")
    print(f"{'odometry: total':<34}{med['total']:>16.1f}")
    cpu = float(np.median(cpu_ms[1:]))
    print(f"{'odometry: total, CPU time':<34}{cpu:>16.1f}   (this process only: unaffected by other load)")
    print(f"frames per second, points + odometry: {1000.0 / med['total']:.1f} (median wall clock), "
          f"{len(frames) / wall:.1f} (all frames, wall clock), {1000.0 / cpu:.1f} (median CPU time)")
    print(f"peak memory (RSS): {peak_rss_mb():.0f} MB ({rss_frames:.0f} MB after loading the frames)")


if __name__ == "__main__":
    main()
