"""One bad radar turn in a sequence: blank, white, a stuck grey level or noise, in place of turn K.

The odometry must bridge such a turn like a missing one (``odometry/turn_judge.py``): its ATE against
the simulator's truth stays within 1.1x the clean run's, and the turn is named. Prints one row per
kind with the ATE, the ratio to the clean run and the bridged turns, then the machine.

    python benchmarks/bad_turn.py data/small_loop [--frame 40] [--config my.yaml]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe_machine  # noqa: E402

from xpress_slam.config import load_config  # noqa: E402
from xpress_slam.datasets import open_sequence  # noqa: E402
from xpress_slam.evaluation.trajectory import evaluate_against_ground_truth  # noqa: E402
from xpress_slam.odometry import OdometryPipeline  # noqa: E402


def bad_image(kind: str, shape: tuple[int, int], seed: int = 0) -> np.ndarray:
    """A turn that shows nothing of the scene."""
    if kind == "blank":
        return np.zeros(shape, np.uint8)
    if kind == "white":
        return np.full(shape, 255, np.uint8)
    if kind == "grey":
        return np.full(shape, 128, np.uint8)
    if kind == "noise":
        return np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)
    raise ValueError(kind)


class WithBadTurn:
    """A sequence whose turn ``index`` is replaced by a bad image of ``kind``."""

    def __init__(self, sequence, index: int, kind: str):
        self._sequence, self.index, self.kind = sequence, index, kind

    def __getattr__(self, name):
        return getattr(self._sequence, name)

    def __len__(self) -> int:
        return len(self._sequence)

    def __getitem__(self, i: int):
        frame = self._sequence[i]
        if i % len(self) == self.index:
            frame = replace(frame, image=bad_image(self.kind, frame.image.shape, i))
        return frame


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequence")
    ap.add_argument("--frame", type=int, default=None, help="the bad turn (default: the middle one)")
    ap.add_argument("--config", default=None)
    args = ap.parse_args()
    seq = open_sequence(args.sequence)
    cfg = load_config(args.config)
    k = len(seq) // 2 if args.frame is None else args.frame
    rows, clean = [], None
    for kind in ("clean", "blank", "white", "grey", "noise"):
        s = seq if kind == "clean" else WithBadTurn(seq, k, kind)
        result = OdometryPipeline(cfg).run(s)
        ate = evaluate_against_ground_truth(result.trajectory, seq.ground_truth, cfg.evaluation).ate_rmse_m
        clean = ate if kind == "clean" else clean
        bridged = [f"{i}: {reason}" for i, _, reason in result.bridged if reason != "missing"]
        rows.append((kind, ate, ate / clean, bridged))
    print(f"{seq.name}, {len(seq)} turns, bad turn {k}")
    print(f"{'turn':<7} {'ATE (m)':>9} {'x clean':>8}  bridged")
    for kind, ate, ratio, bridged in rows:
        print(f"{kind:<7} {ate:9.2f} {ratio:8.2f}  {'; '.join(bridged) or '-'}")
    print(describe_machine())
    return 0


if __name__ == "__main__":
    sys.exit(main())
