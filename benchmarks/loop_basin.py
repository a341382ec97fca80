"""How far off may the initial guess of a loop be and still converge? (not a test)

Pairs of frames of a simulated sequence that truly see one place from two passes (true distance in
a few bins, from tens to hundreds of metres apart) are verified from an initial guess = the true
relative pose moved by ``offset`` metres (in a few directions) and turned by ``--yaw-off`` degrees,
as a drifted odometry would give it:

* **ICP alone**: KISS-ICP's two stages (wide, then fine) from that guess;
* **verification**: the whole ``LoopVerifier`` (polar yaw + odometry yaw hypotheses, the FFT
  translation search over +-``translation_search_m``, ICP, gates), told the same guess as the odometry;
  whether its pose is the true one, and whether its gates accept it (keyframes here are single frames,
  not the pipeline's 3-frame local maps, so the overlap gate is harder to pass).

A trial converges when the result is within ``--tol-m`` and ``--tol-deg`` of the truth (for the
verifier: and accepted). One table: success rate per offset and distance bin.

    .venv/bin/python benchmarks/loop_basin.py data/single_island [--pairs 3] [--yaw-off 3]
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import numpy as np

from machine import describe_machine as machine

OFFSETS_M = (0.0, 25.0, 50.0, 100.0, 200.0, 400.0, 800.0)
DISTANCE_BINS_M = ((0.0, 60.0), (100.0, 200.0), (250.0, 400.0))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequence", type=Path, help="A simulated sequence folder (with true_pose.csv).")
    ap.add_argument("--pairs", type=int, default=3, help="Frame pairs per distance bin.")
    ap.add_argument("--yaw-off", type=float, default=3.0, help="Yaw error of the initial guess (deg).")
    ap.add_argument("--tol-m", type=float, default=5.0, help="Converged: translation error below this (m).")
    ap.add_argument("--tol-deg", type=float, default=1.0, help="... and yaw error below this (deg).")
    ap.add_argument("--min-gap-frames", type=int, default=100, help="Frames between the two passes at least.")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)

    from xpress_slam import load_config, open_sequence
    from xpress_slam.backend.verification import POLAR_N_AZIMUTH, POLAR_N_RANGE, KeyframeData, LoopVerifier
    from xpress_slam.geometry import relative_pose, se2, se2_params
    from xpress_slam.radar.points import extract_points
    from xpress_slam.radar.polar import frame_polar

    print(f"machine: {machine()}")
    cfg = load_config()
    vcfg = cfg.backend.verification
    seq = open_sequence(args.sequence, cfg.dataset)
    truth = seq.ground_truth.interpolate(seq.stamps_ns).se2()
    xy = truth[:, :2, 2]
    rng = np.random.default_rng(0)
    verifier = LoopVerifier(vcfg)

    def keyframe(k: int) -> KeyframeData:
        frame = seq[k]
        polar, _ = frame_polar(frame, POLAR_N_AZIMUTH, POLAR_N_RANGE)
        return KeyframeData(k, extract_points(frame, cfg.points), polar, frame.resolution_m)

    def close(rel: np.ndarray | None, true_rel: np.ndarray) -> bool:
        if rel is None:
            return False
        e = se2_params(relative_pose(true_rel, rel))
        return bool(np.hypot(e[0], e[1]) < args.tol_m and abs(np.rad2deg(e[2])) < args.tol_deg)

    rows = []
    for lo, hi in DISTANCE_BINS_M:
        i, j = np.meshgrid(np.arange(len(xy)), np.arange(len(xy)), indexing="ij")
        d = np.hypot(*(xy[i] - xy[j]).T).T
        ok = np.argwhere((j - i >= args.min_gap_frames) & (d >= lo) & (d < hi))
        if len(ok) == 0:
            print(f"no pair {lo:.0f}-{hi:.0f} m apart")
            continue
        picks = ok[rng.choice(len(ok), size=min(args.pairs, len(ok)), replace=False)]
        for a, b in picks:
            ka, kb = keyframe(int(a)), keyframe(int(b))
            true_rel = relative_pose(truth[a], truth[b])
            maps = verifier._voxel_maps(ka.points, ka.resolution_m)
            for off in OFFSETS_M:
                for direction in (0.0, 0.5 * np.pi, np.pi, 1.5 * np.pi):
                    guess = true_rel @ se2(off * np.cos(direction), off * np.sin(direction), np.deg2rad(args.yaw_off))
                    icp = verifier._icp(kb.points, maps, guess)
                    res = verifier.verify(ka, kb, guess, travelled_m=20_000.0)
                    found = close(res.relative, true_rel)
                    rows.append((lo, hi, off, close(icp, true_rel), found, res.accepted and found))
    rows_a = np.array(rows, float)
    print(f"\n## convergence from a guess `offset` metres and {args.yaw_off:g} deg off the truth "
          f"({args.sequence.name}, {args.pairs} pairs per bin, 4 directions; converged = within "
          f"{args.tol_m:g} m and {args.tol_deg:g} deg; translation search +-{vcfg.translation_search_m:.0f} m)")
    print("| true distance (m) | offset (m) | ICP alone converges (%) | verification finds the true pose (%) | "
          "... and its gates accept it (%) |")
    print("|---|---|---|---|---|")
    for lo, hi in DISTANCE_BINS_M:
        for off in OFFSETS_M:
            sel = (rows_a[:, 0] == lo) & (rows_a[:, 2] == off) if len(rows_a) else np.zeros(0, bool)
            if sel.any():
                print(f"| {lo:.0f}-{hi:.0f} | {off:.0f} | {100 * rows_a[sel, 3].mean():.0f} | "
                      f"{100 * rows_a[sel, 4].mean():.0f} | {100 * rows_a[sel, 5].mean():.0f} |")


if __name__ == "__main__":
    main()
