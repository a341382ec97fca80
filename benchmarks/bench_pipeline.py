"""Benchmark of the whole SLAM pipeline and of the pose-graph optimisation (not a test).

1. Frames per second of ``SlamPipeline`` (odometry, descriptors, retrieval, verification,
   optimisation, with the far-loop search: +-1 km translation search, odometry-proximity candidates,
   set consistency) on 2048 x 2048 frames: a simulated looped sequence (default: the ``demo``
   scenario, 330 frames, written once to a cache folder so that simulating is not timed; reading the
   PNGs is, and is also reported apart).
2. The final optimisation of a synthetic 10,000-node Pose2 graph (a drifting multi-lap route with
   a loop factor every 20 nodes on the later laps): batch Levenberg-Marquardt, GNC, and iSAM2 fed
   incrementally.

    .venv/bin/python benchmarks/bench_pipeline.py [--sequence DIR] [--frames N] [--nodes 10000]
        [--skip-graph] [--skip-pipeline]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np


from machine import describe_machine as machine  # noqa: E402


def bench_pipeline(sequence_dir: Path | None, n_frames: int | None) -> None:
    from xpress_slam import SlamPipeline, load_config, open_sequence
    from xpress_slam.runs.demo_cache import DEMO_CACHE_VERSION
    from xpress_slam.simulation import simulate_to_folder

    if sequence_dir is None:
        cache = Path(os.environ.get("XPRESS_BENCH_CACHE", Path.home() / ".cache" / "xpress_slam" / "bench-demo"))
        sequence_dir = cache / "demo"
        marker = cache / ".complete"
        if not (marker.is_file() and f"cache={DEMO_CACHE_VERSION}" in marker.read_text().split()):
            if sequence_dir.exists():
                import shutil
                shutil.rmtree(sequence_dir)
            cache.mkdir(parents=True, exist_ok=True)
            print(f"simulating the demo scenario into {sequence_dir} (not timed) ...")
            simulate_to_folder("demo", sequence_dir, seed=0)
            marker.write_text(f"demo seed=0 cache={DEMO_CACHE_VERSION}\n")
    cfg = load_config(overrides={"dataset": {"max_frames": n_frames}} if n_frames else None)
    seq = open_sequence(sequence_dir, cfg.dataset)
    size = seq[0].image.shape
    res = SlamPipeline(cfg).run(seq)
    t = res.timings_s
    n = res.n_frames
    print(f"\n## whole pipeline: {seq.name}, {n} frames of {size[1]} x {size[0]} px")
    print("| stage | total s | ms / frame |")
    print("|---|---|---|")
    for k in ("read", "odometry", "descriptor", "retrieval", "verification", "graph", "optimization", "total"):
        print(f"| {k} | {t[k]:.2f} | {1e3 * t[k] / n:.1f} |")
    compute = t["total"] - t["read"]
    print(f"\nframes per second, end to end (with PNG reading): {n / t['total']:.1f}")
    print(f"frames per second, without reading the PNGs:     {n / compute:.1f}")
    print(f"keyframes {res.n_keyframes}, loop candidates {len(res.candidates)}, accepted {len(res.accepted)}, "
          f"wrong {res.n_wrong_loops}; verification {1e3 * t['verification'] / max(len(res.candidates), 1):.0f} "
          f"ms per candidate")
    if res.metrics_odometry is not None:
        print(f"ATE odometry {res.metrics_odometry.ate_rmse_m:.2f} m -> loop-closed "
              f"{res.metrics_optimized.ate_rmse_m:.2f} m")


def synthetic_route(n_nodes: int, lap_nodes: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """True and drifting odometry poses of laps round a circle of ``lap_nodes`` steps of 15 m."""
    from xpress_slam.geometry import relative_pose, se2, se2_params

    step = 15.0
    dyaw = 2 * np.pi / lap_nodes
    truth = [np.eye(3)]
    for _ in range(n_nodes - 1):
        truth.append(truth[-1] @ se2(step, 0.0, dyaw))
    truth = np.array(truth)
    odom = [truth[0]]
    for a, b in zip(truth[:-1], truth[1:]):
        p = se2_params(relative_pose(a, b))
        odom.append(odom[-1] @ se2(p[0] * 1.01 + rng.normal(0, 0.3), p[1] + rng.normal(0, 0.3),
                                   p[2] + np.deg2rad(0.02) + rng.normal(0, np.deg2rad(0.05))))
    return truth, np.array(odom)


def bench_graph(n_nodes: int) -> None:
    from xpress_slam.backend.config import PoseGraphConfig
    from xpress_slam.backend.pose_graph import PoseGraph, chain_graph
    from xpress_slam.geometry import relative_pose

    rng = np.random.default_rng(0)
    lap = 500
    truth, odom = synthetic_route(n_nodes, lap, rng)
    loops = [(j - lap, j) for j in range(lap, n_nodes, 20)]
    print(f"\n## pose graph: {n_nodes} nodes, {n_nodes - 1} odometry factors, {len(loops)} loop factors")
    print("| solver | build s | optimise s | iterations | position error before -> after (max m) |")
    print("|---|---|---|---|---|")
    before = np.hypot(*(odom[:, :2, 2] - truth[:, :2, 2]).T).max()
    for kernel, optimizer in (("cauchy", "lm"), ("gnc", "lm"), ("cauchy", "isam2")):
        cfg = PoseGraphConfig(robust_kernel=kernel, optimizer=optimizer)
        t0 = time.perf_counter()
        if optimizer == "isam2":  # fed as the pipeline does: nodes as they come, update at each loop
            g = PoseGraph(cfg)
            loop_at = {j: i for i, j in loops}
            for k, p in enumerate(odom):
                g.add_pose(p)
                if k:
                    g.add_odometry(k - 1, k, relative_pose(odom[k - 1], p))
                if k in loop_at:
                    i = loop_at[k]
                    g.add_loop(i, k, relative_pose(truth[i], truth[k]))
                    g.update()
        else:
            g = chain_graph(odom, cfg)
            for i, j in loops:
                g.add_loop(i, j, relative_pose(truth[i], truth[j]))
        t1 = time.perf_counter()
        r = g.optimize()
        after = np.hypot(*(r.poses[:, :2, 2] - truth[:, :2, 2]).T).max()
        label = f"{optimizer} + {kernel}" + (" (incremental updates in build)" if optimizer == "isam2" else "")
        print(f"| {label} | {t1 - t0:.2f} | {r.time_s:.2f} | {r.iterations} | {before:.0f} -> {after:.1f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequence", type=Path, default=None, help="Sequence folder (default: simulated demo).")
    ap.add_argument("--frames", type=int, default=None, help="Use only the first N frames.")
    ap.add_argument("--nodes", type=int, default=10_000, help="Nodes of the synthetic graph.")
    ap.add_argument("--skip-pipeline", action="store_true")
    ap.add_argument("--skip-graph", action="store_true")
    args = ap.parse_args()
    import logging
    logging.basicConfig(level=logging.WARNING)
    print(f"machine: {machine()}")
    if not args.skip_graph:
        bench_graph(args.nodes)
    if not args.skip_pipeline:
        bench_pipeline(args.sequence, args.frames)


if __name__ == "__main__":
    main()
