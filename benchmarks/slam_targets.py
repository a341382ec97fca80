"""The SLAM targets on simulated scenarios: ATE with and without loop closure, loops judged by their
pose against ground truth (wrong = more than ``evaluation.loops`` thresholds off: 10 m or 2 deg),
loop recall, speed.

For each scenario (default: single_island, twins_island, complex_island) the sequence is simulated
once into ``--cache/<scenario>`` (seed 0, MOANA layout; reused while its marker holds the same
``simulation_key``: the scenario's config, the seed and the simulator's source), or taken as it is from ``--sequences/<scenario>`` (simulated elsewhere). The
full pipeline runs with the default config (or ``--config``), a run folder is written under
``--out``, and one Markdown table is printed. The odometry's path length over the true one is
printed too: a scale error of the odometry is what loop closure on repeated laps cannot observe.

    .venv/bin/python benchmarks/slam_targets.py [--scenarios single_island,twins_island,complex_island]
        [--cache data/slam_targets] [--sequences DIR] [--out results/slam_targets] [--config YAML]
"""

from __future__ import annotations

import argparse
import hashlib
import logging
import shutil
import time
from pathlib import Path

from machine import describe_machine as machine

SIMULATOR_SOURCES = ("simulation", "radar/polar.py", "geometry.py", "geodesy.py", "types.py", "datasets/moana.py")
"""The package's files (folders: their .py files) whose code makes a simulated sequence on disk."""


def simulation_key(scenario: str, seed: int = 0) -> str:
    """What a cached sequence was made from: the scenario's full config, the seed and the source of the
    simulator and its writer, hashed; a change to any of them makes the sequence again."""
    import xpress_slam
    from xpress_slam.simulation.scenarios import get_scenario

    package = Path(xpress_slam.__file__).parent
    h = hashlib.sha256(get_scenario(scenario).model_dump_json().encode())
    h.update(f"seed={seed}".encode())
    for name in SIMULATOR_SOURCES:
        path = package / name
        for f in sorted(path.glob("*.py")) if path.is_dir() else [path]:
            h.update(f.relative_to(package).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def ensure_sequence(cache: Path, scenario: str, seed: int = 0) -> Path:
    from xpress_slam.simulation import simulate_to_folder

    folder = cache / scenario
    marker = cache / f".{scenario}.complete"
    key = f"simulation={simulation_key(scenario, seed)}"
    if marker.is_file() and folder.is_dir() and key in marker.read_text().split():
        return folder
    if folder.exists():
        shutil.rmtree(folder)
    cache.mkdir(parents=True, exist_ok=True)
    t = time.perf_counter()
    simulate_to_folder(scenario, folder, seed=seed)
    marker.write_text(f"seed={seed} {key}\n")
    print(f"simulated {scenario} into {folder} in {time.perf_counter() - t:.0f} s (not timed below)")
    return folder


def _f(v, digits: int = 2) -> str:
    return "-" if v is None or v != v else f"{v:.{digits}f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="single_island,twins_island,complex_island")
    ap.add_argument("--cache", type=Path, default=Path("data/slam_targets"),
                    help="Where sequences are simulated and reused.")
    ap.add_argument("--sequences", type=Path, default=None,
                    help="Use the sequences already in DIR/<scenario> instead of simulating.")
    ap.add_argument("--out", type=Path, default=Path("results/slam_targets"))
    ap.add_argument("--config", type=Path, default=None)
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)

    from xpress_slam import SlamPipeline, load_config, open_sequence, write_slam_run

    print(f"machine: {machine()}")
    cfg = load_config(args.config)
    rows = []
    for scenario in [s.strip() for s in args.scenarios.split(",") if s.strip()]:
        folder = args.sequences / scenario if args.sequences else ensure_sequence(args.cache, scenario)
        seq = open_sequence(folder, cfg.dataset)
        res = SlamPipeline(cfg).run(seq)
        run_dir = write_slam_run(args.out, res, cfg)
        mo, mc, ev = res.metrics_odometry, res.metrics_optimized, res.loop_evaluation
        truth = res.ground_truth
        length = truth.path_length_m()[-1] if truth is not None else float("nan")
        scale = res.odometry.path_length_m()[-1] / length if truth is not None else float("nan")
        rows.append({
            "scenario": scenario, "frames": str(res.n_frames),
            "loops accepted / candidates": f"{len(res.accepted)} / {len(res.candidates)}",
            "wrong (10 m / 2 deg)": str(res.n_wrong_loops),
            "loop error median / max (m)": f"{_f(ev.error_m_median)} / {_f(ev.error_m_max)}" if ev else "-",
            "loop true distance median / max (m)":
                f"{_f(ev.true_distance_m_median, 0)} / {_f(ev.true_distance_m_max, 0)}" if ev else "-",
            "loop recall (%)": f"{_f(100 * ev.recall, 1)} ({ev.n_recalled}/{ev.n_revisit_keyframes})" if ev else "-",
            "ATE odometry (m)": _f(mo.ate_rmse_m), "ATE loop-closed (m)": _f(mc.ate_rmse_m),
            "ATE reduction (%)": _f(res.ate_reduction_pct, 1),
            "ATE loop-closed / route (%)": _f(100 * mc.ate_rmse_m / length, 3),
            "route (km)": _f(length / 1000.0),
            "odometry path length error (%)": f"{100 * (scale - 1):+.2f}",
            "frames/s": _f(res.frames_per_second, 1), "run folder": str(run_dir),
        })
        print(" | ".join(f"{k}: {v}" for k, v in rows[-1].items()), flush=True)
    keys = list(rows[0]) if rows else []
    print("\n| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        print("| " + " | ".join(r[k] for k in keys) + " |")


if __name__ == "__main__":
    main()
