"""How much the odometry's result swings with its settings: five settings perturbed by -10 % and +10 %,
one at a time, on one sequence; prints the ATE against the truth of each run and max / min over all
of them (the target is <= 1.3 on the demo), then the machine.

    python benchmarks/odometry_robustness.py data/demo [--frames N]

A result that swings far with a small change of a setting is fragile, not tuned: the defaults sit on a
ridge of the cost, and another install, another library version or another recording falls off it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from machine import describe_machine  # noqa: E402

from xpress_slam.config import load_config  # noqa: E402
from xpress_slam.datasets import open_sequence  # noqa: E402
from xpress_slam.datasets.window import frame_window  # noqa: E402
from xpress_slam.evaluation.trajectory import evaluate_against_ground_truth  # noqa: E402
from xpress_slam.odometry import OdometryPipeline  # noqa: E402

PERTURBED = {
    "odometry.initial_threshold_m": 3.0,  # x the resolution where the default is derived (None)
    "odometry.min_threshold_m": 1.0,
    "odometry.voxel_size_m": 4.0,
    "odometry.rotation_min_peak_ratio": None,
    "odometry.min_motion_m": None,
}
"""Setting -> its default in pixels when the default is derived from the resolution (None: the field's own)."""


def _default(cfg, key: str, pixels: float | None, resolution_m: float) -> float:
    section, name = key.split(".")
    value = getattr(getattr(cfg, section), name)
    return float(pixels * resolution_m) if value is None and pixels is not None else float(value)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequence")
    ap.add_argument("--frames", type=int, default=None)
    args = ap.parse_args()
    seq = open_sequence(args.sequence)
    if args.frames:
        seq = frame_window(seq, 0, args.frames)
    base = load_config()
    runs: list[tuple[str, float]] = []

    def ate_of(overrides: dict) -> float:
        cfg = load_config(None, overrides)
        result = OdometryPipeline(cfg).run(seq)
        return evaluate_against_ground_truth(result.trajectory, seq.ground_truth, cfg.evaluation).ate_rmse_m

    runs.append(("defaults", ate_of({})))
    for key, pixels in PERTURBED.items():
        section, name = key.split(".")
        value = _default(base, key, pixels, seq.settings.resolution_m)
        for factor in (0.9, 1.1):
            new = value * factor
            runs.append((f"{key} = {new:g}", ate_of({section: {name: new}})))
        print(f"{runs[-2][0]}: {runs[-2][1]:.2f} m, {runs[-1][0]}: {runs[-1][1]:.2f} m", flush=True)
    ates = [a for _, a in runs]
    print(f"\n{seq.name}: odometry ATE (truth, Umeyama) over {len(runs)} runs")
    for name, ate in runs:
        print(f"  {name:<45} {ate:8.2f} m")
    print(f"max / min = {max(ates) / min(ates):.2f} (target <= 1.3)")
    print(describe_machine())
    return 0


if __name__ == "__main__":
    sys.exit(main())
