"""The clutter front-end against the simulator's truth: recall of compact echoes, removal of clutter.

For each scenario, every ``--step``-th frame is simulated in memory (seed 0) with its mean-power
components; a pixel is a compact echo (land face, vessel, buoy) when the echo is at least 3 dB above
the clutter there, clutter (rain, sea) in the opposite case (``evaluation.clutter``). Of the pixels
that reach each ``--thresholds`` intensity - what a thresholding stage would use - the table gives
the share of compact-echo pixels the front-end keeps and of clutter pixels it removes. The frames
are read through the front-end's sequence wrapper (``datasets.filtered``), so the scan-to-scan
correlation with the neighbouring turns applies when configured (``clutter_filter.scan_correlation``).

    .venv/bin/python benchmarks/clutter_frontend.py [--scenarios single_island_storm,single_island]
        [--step 40] [--thresholds 1,90,128] [--config YAML]
"""

from __future__ import annotations

import argparse
import time

from machine import describe_machine as machine

DEFAULT_SCENARIOS = "single_island,single_island_rain,single_island_sea,single_island_storm,complex_island_rain," \
                    "complex_island_sea"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default=DEFAULT_SCENARIOS)
    ap.add_argument("--step", type=int, default=40, help="Score every n-th frame.")
    ap.add_argument("--thresholds", default="1,90,128", help="Intensities a pixel must reach to be scored.")
    ap.add_argument("--config", default=None, help="YAML of the xpress-slam config (its clutter_filter section).")
    args = ap.parse_args()

    from tqdm import tqdm

    from xpress_slam.config import load_config
    from xpress_slam.evaluation.clutter import ClutterScores, score_clutter_filter
    from xpress_slam.datasets.filtered import ClutterFilteredSequence
    from xpress_slam.simulation import get_scenario, simulate
    from xpress_slam.simulation.weather import truth_masks

    print(f"machine: {machine()}")
    filter_cfg = load_config(args.config).clutter_filter
    print(f"scan correlation: {filter_cfg.scan_correlation} ({filter_cfg.scan_neighbours})")
    thresholds = [int(t) for t in args.thresholds.split(",")]
    header = "| scenario | frames | ms/frame | " + " | ".join(
        f"echo recall @{t} | clutter removed @{t}" for t in thresholds) + " |"
    rows = []
    total = {t: ClutterScores(0, 0, 0, 0) for t in thresholds}
    for name in [s.strip() for s in args.scenarios.split(",") if s.strip()]:
        sim = simulate(get_scenario(name), seed=0)
        filtered = ClutterFilteredSequence(sim, filter_cfg)
        frames = range(args.step // 2, len(sim), args.step)
        scores = {t: ClutterScores(0, 0, 0, 0) for t in thresholds}
        spent = 0.0
        for i in tqdm(frames, desc=name, leave=False):
            image, echo, clutter = truth_masks(sim, i)
            t0 = time.perf_counter()
            keep = filtered.keep_mask(i)  # (its neighbours rendered and filtered too)
            spent += time.perf_counter() - t0
            for t in thresholds:
                scores[t] = scores[t] + score_clutter_filter(image, keep, echo, clutter, t)
        for t in thresholds:
            total[t] = total[t] + scores[t]
        rows.append((name, len(frames), 1e3 * spent / max(len(frames), 1), scores))
    print(header)
    print("|" + "---|" * (3 + 2 * len(thresholds)))

    def rate(v: float) -> str:
        return "n/a" if v != v else f"{100 * v:.1f} %"

    for name, n, ms, scores in rows + [("all", sum(r[1] for r in rows), float("nan"), total)]:
        cells = " | ".join(f"{rate(scores[t].echo_recall)} | {rate(scores[t].clutter_removal)}" for t in thresholds)
        print(f"| {name} | {n} | {'n/a' if ms != ms else f'{ms:.0f}'} | {cells} |")


if __name__ == "__main__":
    main()
