"""The radar timing calibration on the 7 timing cases of each island preset: found, truth, confidence.

Renders (once; 100 turns of each case, the full-size preset unless ``--image-size``):

    for p in single_island twins_island complex_island; do
      for c in none clockwise_start ... counterclockwise_end; do
        xpress-slam simulate $p --out ROOT/${p}_$c --frames 100 --config CASE.yaml   # sensor: {...}
      done
    done

or let this script render them: ``--render`` writes the missing ones under ROOT first. Then

    .venv/bin/python benchmarks/timing_calibration.py ROOT [--render] [--image-size 512] [--presets ...]

Each case's first ``CALIBRATION_TURNS`` turns go through ``odometry.timing.calibrate_timing`` as a run whose
files state nothing would read them; the table gives the found intra-scan motion / sense / stamp moment with
each confidence and whether each would be applied (at ``MIN_CONFIDENCE``), against the truth; and what the
GPS track could tell of the stamp moment at best (``stamp_moment_from_gps`` on the true poses); with
``--odometry`` also what it tells from this project's odometry over the same turns (slow).

    .venv/bin/python benchmarks/timing_calibration.py ROOT --seeds 6 --presets twins_island --case none

instead renders 6 sessions (seeds 1-6, in memory, 1024 px) of one case and prints the gain's scatter over
them against the standard error the calibration reports (how honest its confidence is).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from machine import describe_machine
from xpress_slam.datasets import open_sequence
import numpy as np

from xpress_slam.odometry.timing import CALIBRATION_TURNS, MIN_CONFIDENCE, calibrate_timing, stamp_moment_from_gps
from xpress_slam.types import STAMP_MOMENTS

PRESETS = ("single_island", "twins_island", "complex_island")
CASES = {"none": {"intra_scan_motion": False},
         **{f"{d}_{m}": {"rotation_direction": d, "stamp_moment": m}
            for d in ("clockwise", "counterclockwise") for m in ("start", "middle", "end")}}


def render(root: Path, preset: str, case: str, image_size: int | None) -> Path:
    from xpress_slam.simulation import get_scenario, simulate, write_sequence

    out = root / f"{preset}_{case}"
    if (out / "radar_meta.yaml").is_file():
        return out
    overrides = {"sensor": dict(CASES[case])}
    if image_size:
        base = get_scenario(preset).sensor
        overrides["sensor"].update(image_size_px=image_size,
                                   resolution_m=base.resolution_m * base.image_size_px / image_size)
    write_sequence(simulate(get_scenario(preset, overrides), seed=0, n_frames=100), out)
    return out


def applied(cal) -> str:
    """What a run whose files state nothing would apply: each item found with MIN_CONFIDENCE, else '?'."""
    values = (("intra_scan_motion", "motion" if cal.intra_scan_motion else "none"),
              ("rotation_direction", cal.rotation_direction), ("stamp_moment", cal.stamp_moment))
    return "/".join(v if cal.settled(k) else "?" for k, v in values)


def moment_with_true_poses(seq, case: str) -> tuple[str, float]:
    """The stamp moment against the sequence's GPS from the poses a perfect odometry would give (the true
    pose at the middle of each turn): what the GPS can tell at best over these turns."""
    moment = CASES[case].get("stamp_moment", "middle")
    n = min(CALIBRATION_TURNS, len(seq))
    stamps = seq.stamps_ns[1:n - 1]  # half a turn before the first stamp and after the last, truth has no pose
    shift = int(round((0.5 - STAMP_MOMENTS[moment]) * seq.settings.rotation_period_s * 1e9))
    poses = seq.ground_truth.interpolate(stamps + shift).se2()
    found, conf, _, _ = stamp_moment_from_gps(poses, stamps, seq.settings.rotation_period_s, seq.gps,
                                              seq.geodetic_origin)
    return found, conf


def moment_with_odometry(seq, case: str) -> tuple[str, float]:
    """The stamp moment against the GPS from this project's odometry over the same turns (full size, frames
    deskewed to the middle of their turns by the true sense)."""
    from dataclasses import replace

    from xpress_slam.odometry import RadarOdometry

    settings = replace(seq.settings, stamp_moment="middle")
    odometry = RadarOdometry()
    n = min(CALIBRATION_TURNS, len(seq))
    poses = np.array([odometry.register_frame(replace(seq[i], settings=settings)).pose for i in range(n)])
    found, conf, _, _ = stamp_moment_from_gps(poses, seq.stamps_ns[:n], seq.settings.rotation_period_s, seq.gps,
                                              seq.geodetic_origin)
    return found, conf


def odometry_column(seq, case: str) -> str:
    if case == "none":
        return "       -"
    found, conf = moment_with_odometry(seq, case)
    return f"  {found:>6s} {conf:4.2f}"


def seed_scatter(preset: str, case: str, seeds: int, image_size: int) -> None:
    """The gain's scatter over sessions (seeds 1..N, rendered in memory) against the standard error the
    calibration reports: how honest its confidence is (``SE_INFLATION``)."""
    from xpress_slam.simulation import get_scenario, simulate

    base = get_scenario(preset).sensor
    overrides = {"sensor": {**CASES[case], "image_size_px": image_size,
                            "resolution_m": base.resolution_m * base.image_size_px / image_size}}
    gains, ses = [], []
    for seed in range(1, seeds + 1):
        sim = simulate(get_scenario(preset, overrides), seed=seed, n_frames=CALIBRATION_TURNS)
        cal = calibrate_timing([sim[i] for i in range(len(sim))])
        gains.append(cal.scores["shear_gain"])
        ses.append(cal.scores["shear_gain_se"])
        print(f"{preset} {case} seed {seed}: gain {gains[-1]:+.2f} +- {ses[-1]:.2f}, motion {cal.intra_scan_motion} "
              f"({cal.confidence['intra_scan_motion']:.2f}), {cal.rotation_direction}", flush=True)
    print(f"{preset} {case}: gain {np.mean(gains):+.2f}, std over seeds {np.std(gains, ddof=1):.2f}, "
          f"mean reported standard error {np.mean(ses):.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path)
    ap.add_argument("--render", action="store_true", help="render the missing cases under ROOT first")
    ap.add_argument("--image-size", type=int, default=None)
    ap.add_argument("--presets", nargs="+", default=list(PRESETS))
    ap.add_argument("--odometry", action="store_true",
                    help="also the stamp moment the GPS names for this project's odometry over the turns (slow)")
    ap.add_argument("--seeds", type=int, default=0,
                    help="instead: the gain's scatter over this many sessions of --case (in memory, --image-size)")
    ap.add_argument("--case", default="none", choices=list(CASES))
    args = ap.parse_args()
    print(describe_machine())
    if args.seeds:
        for preset in args.presets:
            seed_scatter(preset, args.case, args.seeds, args.image_size or 1024)
        return
    print(f"{'sequence':40s} {'truth':23s} {'found':23s} {'applied (motion/sense/moment)':30s} motion sense "
          f"moment  gain+-se  cpu_s  GPS+true-poses moment, confidence" + ("  GPS+odometry" if args.odometry else ""))
    for preset in args.presets:
        for case in CASES:
            path = render(args.root, preset, case, args.image_size) if args.render else args.root / f"{preset}_{case}"
            seq = open_sequence(path)
            frames = [seq[i] for i in range(min(CALIBRATION_TURNS, len(seq)))]
            t0 = time.process_time()
            cal = calibrate_timing(frames)
            cpu_s = time.process_time() - t0
            found = cal.rotation_direction if cal.intra_scan_motion else "none"  # the moment: not from radar
            c = cal.confidence
            gps_moment, gps_conf = moment_with_true_poses(seq, case) if case != "none" else ("-", float("nan"))
            print(f"{path.name:40s} {case:23s} {found:23s} {applied(cal):30s} {c['intra_scan_motion']:6.3f} "
                  f"{c['rotation_direction']:5.3f} {c['stamp_moment']:6.3f}  {cal.scores['shear_gain']:+.2f}+-"
                  f"{cal.scores['shear_gain_se']:.2f} {cpu_s:4.1f}  {gps_moment:>6s} {gps_conf:4.2f}"
                  + (odometry_column(seq, case) if args.odometry else ""), flush=True)
    print(f"applied: items found with confidence >= {MIN_CONFIDENCE} ('?': the reader's assumption stays); "
          "confidences: motion, sense (given motion), moment (1/3: radar alone cannot tell); the last two "
          "columns: the moment the GPS track names for the true poses (the best any odometry could do)")


if __name__ == "__main__":
    main()
