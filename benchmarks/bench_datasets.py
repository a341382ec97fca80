"""Reader speed: opening and reading frames of each layout, on synthetic sequences written to a temp dir.

    .venv/bin/python benchmarks/bench_datasets.py [--frames 200] [--size 2048] [--bag-frames 2000]

Prints, per format: the time to open (index) the sequence, and frames per second reading every frame
in order (decode, inversion, orientation). The bag case also reads frames in random order, to show
whether the per-frame seek grows with the bag (it should not much: one indexed query per frame).
The frames are radar-like noise with a few bright blobs, written as PNG (compression 1).
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from xpress_slam.datasets import open_sequence  # noqa: E402
from xpress_slam.datasets.config import DatasetConfig  # noqa: E402


from machine import describe_machine as machine  # noqa: E402


def frame(size: int, rng: np.random.Generator) -> np.ndarray:
    img = (rng.random((size, size)) ** 8 * 120).astype(np.uint8)
    for _ in range(30):
        r, c = rng.integers(0, size, 2)
        cv2.circle(img, (int(c), int(r)), int(rng.integers(2, size // 60 + 3)), 230, -1)
    return img


def time_reads(seq, order) -> float:
    t = time.perf_counter()
    for i in order:
        seq[int(i)]
    return len(order) / (time.perf_counter() - t)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--size", type=int, default=2048)
    ap.add_argument("--bag-frames", type=int, default=2000, help="frames of the (small-image) bag")
    ap.add_argument("--bag-size", type=int, default=256)
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    rng = np.random.default_rng(0)
    print(f"machine: {machine()}")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        imgs = [frame(args.size, rng) for _ in range(min(args.frames, 10))]
        t0 = 1_690_000_000_000_000_000
        moana = root / "island" / "sensor_data" / "X_band_radar"
        pohang = root / "pohang" / "radar" / "images"
        moana.mkdir(parents=True)
        pohang.mkdir(parents=True)
        png = [cv2.IMWRITE_PNG_COMPRESSION, 1]
        with open(root / "pohang" / "radar" / "timestamp.txt", "w") as fh:
            for i in range(args.frames):
                s = t0 + i * 2_500_000_000
                cv2.imwrite(str(moana / f"{s}.png"), imgs[i % len(imgs)], png)
                cv2.imwrite(str(pohang / f"{i:06d}.png"), 255 - imgs[i % len(imgs)], png)
                fh.write(f"{s // 10**9}.{s % 10**9:09d}\t{i:06d}\n")
        for name, path, cfg in (("moana", root / "island", None), ("pohang", root / "pohang", None)):
            t = time.perf_counter()
            seq = open_sequence(path, cfg)
            opened = time.perf_counter() - t
            fps = time_reads(seq, range(len(seq)))
            print(f"{name:8s} {len(seq):5d} frames of {args.size} px: open {opened * 1e3:7.1f} ms, "
                  f"read {fps:6.1f} frames/s")

        from layouts import write_rosbag

        for version in (1, 2):
            bag = root / f"bag{version}" / ("r.bag" if version == 1 else "r")
            write_rosbag(bag, version=version, n=args.bag_frames, size=args.bag_size, compressed=True, gps=True)
            t = time.perf_counter()
            seq = open_sequence(bag, DatasetConfig(resolution_m=2.0))
            opened = time.perf_counter() - t
            seq_fps = time_reads(seq, range(len(seq)))
            rnd_fps = time_reads(seq, rng.permutation(len(seq))[:200])
            print(f"rosbag{version}  {len(seq):5d} frames of {args.bag_size} px (CompressedImage): open "
                  f"{opened * 1e3:7.1f} ms, read in order {seq_fps:6.1f} frames/s, random {rnd_fps:6.1f} frames/s")


if __name__ == "__main__":
    main()
