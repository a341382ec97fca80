"""Place-recognition speed: XPRESS retrieval vs database size, and descriptor extraction per frame.

    .venv/bin/python benchmarks/bench_place_recognition.py [--frame PNG | --sequence DIR] [--sizes 1000,10000,100000]

Retrieval uses synthetic descriptors (N = 100 unit vectors, cluster counts uniform in 0..300, p = 10 or --p):
the time of one ``XpressRecognizer.query`` (k = 1) through the cluster-count index, with and without an
id bound (the intra-session recent-window exclusion), by matrix product and through the KD-trees.
Extraction runs on a synthetic 2048 x 2048 radar-like frame (islands, vessels, speckle), the PNG given,
or 10 frames spread over a sequence (``--sequence``, any format ``xpress-slam info`` reads), once with
OpenCV's default threads and once on one thread (OpenCV's labelling is parallel: with two threads the
process CPU time exceeds the wall time).
"""

from __future__ import annotations

import argparse
import os
import time

import cv2
import numpy as np

from xpress_slam.place_recognition import PlaceRecognitionConfig, make_place_recognizer
from xpress_slam.place_recognition.database import BRUTE_FORCE_MAX, ClusterCountIndex
from xpress_slam.place_recognition.xpress import (CURVE_AZIMUTHS, binarize, cluster_ellipses, polar_curve_histogram,
                                              xpress_descriptor)
from xpress_slam.types import RadarFrame, RadarSettings


from machine import describe_machine as machine  # noqa: E402


def synthetic_frame(size: int = 2048, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = np.zeros((size, size), np.uint8)
    c = size // 2
    for _ in range(25):  # islands: large irregular blobs
        pts = rng.normal(0, 1, (12, 2)) * rng.uniform(10, 60) + rng.integers(150, size - 150, 2)
        cv2.fillPoly(img, [cv2.convexHull(pts.astype(np.int32))], int(rng.integers(160, 255)))
    for _ in range(200):  # vessels
        x, y = rng.integers(50, size - 50, 2)
        cv2.ellipse(img, (int(x), int(y)), (int(rng.integers(2, 8)), int(rng.integers(1, 4))),
                    float(rng.uniform(0, 180)), 0, 360, int(rng.integers(140, 255)), -1)
    speckle = rng.random((size, size)) < 0.003
    img[speckle] = rng.integers(100, 255, int(speckle.sum()))
    yy, xx = np.ogrid[:size, :size]
    img[(xx - c) ** 2 + (yy - c) ** 2 > (size // 2) ** 2] = 0
    return img


def bench(fn, repeat: int, per_call: int = 1) -> str:
    """'wall / cpu' ms per item (fn handles per_call items): on a shared machine the process CPU time
    (all threads) is the fairer number, wall time includes waiting for a core."""
    fn()
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(repeat):
        fn()
    wall = (time.perf_counter() - t0) / (repeat * per_call) * 1e3
    cpu = (time.process_time() - c0) / (repeat * per_call) * 1e3
    return f"{wall:8.2f} / {cpu:6.2f}"


def retrieval(sizes: list[int], p: int = 10, n_queries: int = 500) -> None:
    print(f"\nXPRESS retrieval (ms per query, k = 1, N = 100, p = {p}, cluster counts uniform in 0..300)")
    print("wall ms (process CPU ms in brackets)")
    print(f"{'database':>10} {'candidates':>10} {'auto':>16} {'auto+max_id':>12} {'brute':>16} {'kd-tree':>16}")
    rng = np.random.default_rng(0)
    for n in sizes:
        vecs = rng.random((n, 100)).astype(np.float32) ** 4  # sparse-ish, positive like V_ESS
        vecs /= np.linalg.norm(vecs, axis=1, keepdims=True)
        counts = rng.integers(0, 301, n)
        qs = rng.random((n_queries, 100)).astype(np.float32) ** 4
        qs /= np.linalg.norm(qs, axis=1, keepdims=True)
        qc = rng.integers(0, 301, n_queries)
        times = {}
        for label, bfm in (("auto", BRUTE_FORCE_MAX), ("brute", 10 ** 9), ("kd", 0)):
            idx = ClusterCountIndex(p, brute_force_max=bfm)
            for i in range(n):
                idx.add(i, int(counts[i]), vecs[i])
            idx.rebuild()
            for j in range(min(20, n_queries)):  # warm-up: builds the lazy KD-trees
                idx.query(qs[j], int(qc[j]), 1)
            t0, c0 = time.perf_counter(), time.process_time()
            for j in range(n_queries):
                idx.query(qs[j], int(qc[j]), 1)
            times[label] = (time.perf_counter() - t0) / n_queries * 1e3
            times[label + "_cpu"] = (time.process_time() - c0) / n_queries * 1e3
            if label == "auto":
                t0 = time.perf_counter()
                for j in range(n_queries):
                    idx.query(qs[j], int(qc[j]), 1, max_id=n - 50)
                times["auto+max_id"] = (time.perf_counter() - t0) / n_queries * 1e3
        cand = np.mean([np.sum(np.abs(counts - c) <= p) for c in qc[:50]])
        def both(k: str) -> str:
            return f"{times[k]:.3f} ({times[k + '_cpu']:.3f})"
        print(f"{n:>10} {cand:>10.0f} {both('auto'):>16} {times['auto+max_id']:>12.3f} "
              f"{both('brute'):>16} {both('kd'):>16}")


def extraction(images: list[np.ndarray], settings: RadarSettings, repeat: int = 10) -> None:
    cfg = PlaceRecognitionConfig()
    x = cfg.xpress
    blind = settings.min_range_m / settings.resolution_m
    size = images[0].shape[0]
    ds = [xpress_descriptor(im, x, blind) for im in images]
    echo = np.mean([int((im >= x.binary_threshold).sum()) for im in images])
    print(f"\nDescriptor extraction on {len(images)} frame(s) of {size} x {size} px "
          f"({np.mean([d.cluster_count for d in ds]):.0f} clusters, {echo:.0f} pixels >= {x.binary_threshold} "
          "on average), ms per frame, wall / process CPU")
    binaries = [binarize(im, x.binary_threshold, blind, x.clutter_k) for im in images]
    ells = [d.ellipses for d in ds]

    def row(label: str, fn) -> None:
        print(f"  {label:<28} {bench(lambda: [fn(i) for i in range(len(images))], repeat, len(images))}")

    for threads in (cv2.getNumThreads(), 1):
        cv2.setNumThreads(threads)
        print(f" OpenCV threads: {threads}")
        row("XPRESS total", lambda i: xpress_descriptor(images[i], x, blind))
        row("  binarise + clutter + blind", lambda i: binarize(images[i], x.binary_threshold, blind, x.clutter_k))
        row("  CCL + moments", lambda i: cluster_ellipses(binaries[i], x.min_cluster_size_px))
        row("  polar curves -> V_ESS", lambda i: polar_curve_histogram(ells[i], size, x.descriptor_size, CURVE_AZIMUTHS))
    cv2.setNumThreads(-1)
    frame = RadarFrame(0, images[0], settings)
    for m in ("ringkey", "scancontext", "referee", "radvlad", "fft-radvlad"):
        pr = make_place_recognizer(m, cfg)
        print(f"  {m:<28} {bench(lambda: pr.describe(frame), max(3, repeat // 2))}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frame", help="a radar PNG to time the extraction on (default: synthetic)")
    ap.add_argument("--sequence", help="time the extraction on 10 frames spread over this sequence")
    ap.add_argument("--sizes", default="1000,10000,100000")
    ap.add_argument("--p", type=int, default=10, help="cluster-count tolerance of the retrieval")
    args = ap.parse_args()
    print(machine())
    print(f"load average: {os.getloadavg()}")
    if args.sequence:
        from xpress_slam.datasets import open_sequence
        seq = open_sequence(args.sequence)
        frames = [seq[int(i)] for i in np.linspace(0, len(seq) - 1, 10)]
        images, settings = [f.image for f in frames], frames[0].settings
        print(f"frames: {args.sequence} ({len(seq)} frames, 10 spread over it)")
    else:
        image = cv2.imread(args.frame, cv2.IMREAD_GRAYSCALE) if args.frame else synthetic_frame()
        if image is None:
            raise SystemExit(f"cannot read {args.frame}")
        images, settings = [image], RadarSettings(image_size_px=image.shape[0])
    extraction(images, settings)
    retrieval([int(s) for s in args.sizes.split(",")], args.p)


if __name__ == "__main__":
    main()
