"""Which part of the clutter front-end's output spoils the odometry in weather: the front-end's image against
the simulator's truth.

Frames ``--first`` to ``--last`` of a scenario are simulated in memory with their mean-power components
(``simulation.weather.truth_masks``: a pixel is a compact echo where the echo is at least 3 dB above the
clutter) and registered by ``RadarOdometry`` three times, from a fresh map:

* ``front-end``: the front-end's image (``clutter_filter`` of ``--config``), as ``xpress-slam odometry`` uses it;
* ``front-end, truth clutter removed``: that image where the truth, dilated by 3 px, says echo - what the
  front-end kept of sea spikes and rain is gone, what it lost of land is still lost;
* ``perfect front-end``: the raw image where the dilated truth says echo - every land pixel, no clutter.

Per step against the true motion: mean and standard deviation of the along-track and yaw errors, and the
error of the segment's end (distance, yaw) over its length.

    .venv/bin/python benchmarks/weather_odometry_oracle.py single_island_sea --seed 1 --first 250 --last 340
        [--config configs/weather.yaml]
"""

from __future__ import annotations

import argparse

import numpy as np

from machine import describe_machine as machine


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--first", type=int, default=250)
    ap.add_argument("--last", type=int, default=340, help="First frame not registered.")
    ap.add_argument("--config", default="configs/weather.yaml")
    args = ap.parse_args()

    import cv2
    from tqdm import tqdm

    from xpress_slam.config import load_config
    from xpress_slam.datasets.filtered import ClutterFilteredSequence
    from xpress_slam.geometry import relative_pose, se2, se2_params
    from xpress_slam.odometry import RadarOdometry
    from xpress_slam.simulation import get_scenario, simulate
    from xpress_slam.simulation.weather import truth_masks
    from xpress_slam.types import RadarFrame

    print(f"machine: {machine()}")
    cfg = load_config(args.config)
    sim = simulate(get_scenario(args.scenario), seed=args.seed)
    filtered = ClutterFilteredSequence(sim, cfg.clutter_filter)
    frames = range(args.first, min(args.last, len(sim)))
    kernel = np.ones((7, 7), np.uint8)
    images: dict[str, list[RadarFrame]] = {"front-end": [], "front-end, truth clutter removed": [],
                                           "perfect front-end": []}
    for i in tqdm(frames, desc="render", leave=False):
        raw, echo, _ = truth_masks(sim, i)
        kept = filtered[i]
        near = cv2.dilate(echo.astype(np.uint8), kernel) > 0
        for name, image in zip(images, [kept.image, np.where(near, kept.image, 0), np.where(near, raw, 0)]):
            images[name].append(RadarFrame(kept.stamp_ns, image.astype(np.uint8), kept.settings, i))
    gt = sim.ground_truth
    truth = [se2(gt.x[i], gt.y[i], gt.yaw[i]) for i in frames]
    length = sum(np.hypot(*relative_pose(a, b)[:2, 2]) for a, b in zip(truth, truth[1:]))
    print(f"{args.scenario} seed {args.seed}, frames {frames.start}-{frames.stop - 1}, {length:.0f} m, "
          f"config {args.config}")
    print("| image | along-track error per step, mean / sd (m) | yaw error per step, mean / sd (deg) | "
          "end error (m) | end yaw error (deg) |")
    print("|---|---|---|---|---|")
    for name, seq in images.items():
        odo = RadarOdometry(cfg.odometry, cfg.points)
        est = [odo.register_frame(f).pose for f in tqdm(seq, desc=name, leave=False)]
        err = np.array([se2_params(relative_pose(a, b)) - se2_params(relative_pose(c, d))
                        for a, b, c, d in zip(est, est[1:], truth, truth[1:])])
        end = se2_params(relative_pose(relative_pose(truth[0], truth[-1]), relative_pose(est[0], est[-1])))
        print(f"| {name} | {err[:, 0].mean():+.2f} / {err[:, 0].std():.2f} | {np.rad2deg(err[:, 2].mean()):+.3f} / "
              f"{np.rad2deg(err[:, 2].std()):.3f} | {np.hypot(end[0], end[1]):.1f} | {np.rad2deg(end[2]):+.2f} |")


if __name__ == "__main__":
    main()
