"""Where the cost of the antenna's turn comes from: the odometry with each turn's points placed by the
simulator's true motion during the turn (an oracle), against the odometry's own estimate.

The true motion over a turn is taken from the true poses at the stamps (the centred difference of the
turns before and after, one turn apart), so the oracle needs a simulated sequence with its truth. If the
oracle's drift falls to that of the same route rendered without intra-scan motion, the motion estimate is
what costs; if not, the cost lies elsewhere (the image priors or the points of the sheared image).

    python benchmarks/motion_oracle.py data/single_island [--frames N]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe_machine  # noqa: E402

import xpress_slam.odometry.radar_odometry as core  # noqa: E402
from xpress_slam.config import load_config  # noqa: E402
from xpress_slam.datasets import open_sequence  # noqa: E402
from xpress_slam.datasets.window import frame_window  # noqa: E402
from xpress_slam.evaluation.trajectory import evaluate_against_ground_truth  # noqa: E402
from xpress_slam.odometry import OdometryPipeline  # noqa: E402
from xpress_slam.odometry.continuous import twist_between  # noqa: E402


def true_twists(sequence) -> dict[int, np.ndarray]:
    """Per stamp: the true twist over one turn, centred on it (from the true poses one turn either side)."""
    truth = sequence.ground_truth.interpolate(sequence.stamps_ns).se2()
    period = sequence.settings.rotation_period_s
    dt = np.diff(sequence.stamps_ns) * 1e-9
    out = {}
    for i in range(len(truth)):
        a, b = max(i - 1, 0), min(i + 1, len(truth) - 1)
        turns = float(np.sum(dt[a:b])) / period
        out[int(sequence.stamps_ns[i])] = twist_between(truth[a], truth[b], turns) if turns > 0 else np.zeros(3)
    return out


def run(sequence, oracle: dict[int, np.ndarray] | None):
    """The odometry's metrics against the truth; with ``oracle`` every turn's points placed by its true twist."""
    guessed, register = core.twist_between, core.RadarOdometry.register_frame
    stamp = {"ns": None}

    def register_frame(self, frame):
        stamp["ns"] = int(frame.stamp_ns)
        return register(self, frame)

    if oracle is not None:
        core.RadarOdometry.register_frame = register_frame
        core.twist_between = lambda previous, pose, turns: oracle[stamp["ns"]]
    try:
        cfg = load_config()
        result = OdometryPipeline(cfg).run(sequence)
    finally:
        core.twist_between, core.RadarOdometry.register_frame = guessed, register
    return evaluate_against_ground_truth(result.trajectory, sequence.ground_truth, cfg.evaluation)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequence")
    ap.add_argument("--frames", type=int, default=None)
    args = ap.parse_args()
    seq = open_sequence(args.sequence)
    if args.frames:
        seq = frame_window(seq, 0, args.frames)
    rows = [("estimated (default)", run(seq, None)), ("true motion (oracle)", run(seq, true_twists(seq)))]
    print(f"{seq.name}, {len(seq)} turns, intra-scan motion: {seq.settings.intra_scan_motion}")
    for name, m in rows:
        print(f"  {name:<22} drift {m.drift_pct:.2f} %  ATE {m.ate_rmse_m:.2f} m  {m.drift_deg_per_100m:.3f} deg/100 m")
    print(describe_machine())
    return 0


if __name__ == "__main__":
    sys.exit(main())
