"""XPRESS descriptor and its cluster-count database, against known answers."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from xpress_slam.place_recognition import PlaceRecognitionConfig, make_place_recognizer, xpress_descriptor
from xpress_slam.place_recognition.config import XpressConfig
from xpress_slam.place_recognition.database import ClusterCountIndex
from xpress_slam.place_recognition.xpress import (binarize, cluster_ellipses, draw_ellipses, polar_curve_histogram,
                                                  range_histogram)
from xpress_slam.radar.clutter import clutter_mask
from xpress_slam.radar.polar import cartesian_to_polar
from xpress_slam.types import RadarFrame, RadarSettings


def _angle_diff_deg(a: float, b: float) -> float:
    """Difference of two axis orientations (mod 180 degrees)."""
    d = (np.degrees(a) - b + 90.0) % 180.0 - 90.0
    return abs(d)


@pytest.mark.parametrize("angle_deg", [0.0, 30.0, 75.0, 120.0, -40.0])
def test_ellipse_of_a_drawn_rotated_blob(angle_deg):
    img = np.zeros((512, 512), np.uint8)
    cv2.ellipse(img, (300, 200), (40, 15), angle_deg, 0, 360, 255, -1)
    e = cluster_ellipses(binarize(img, 128), 4)
    assert e.shape == (1, 5)
    xc, yc, a, b, theta = e[0]
    assert abs(xc - 300) < 1 and abs(yc - 200) < 1
    # a = 2 sqrt(lambda_1) is the semi-axis of a uniformly filled ellipse
    assert abs(a - 40) < 1 and abs(b - 15) < 1
    assert _angle_diff_deg(theta, angle_deg) < 1.0


def test_cluster_count_of_known_blobs_small_ones_dropped_diagonal_touch_joins():
    img = np.zeros((512, 512), np.uint8)
    centres = [(80, 80), (200, 90), (400, 100), (90, 400), (250, 420), (420, 380)]
    for c in centres:
        cv2.circle(img, c, 6, 255, -1)
    img[300, 300] = img[302, 150] = 255  # single-pixel specks: below min_cluster_size_px
    img[150:152, 420:422] = 255  # a 4-pixel square: exactly the minimum size, kept
    # two 3x3 squares touching only at a corner: one cluster under 8-connectivity
    img[250:253, 100:103] = 255
    img[253:256, 103:106] = 255
    d = xpress_descriptor(img, XpressConfig(min_cluster_size_px=4))
    assert d.cluster_count == len(centres) + 2
    assert d.ellipses.shape == (d.cluster_count, 5)


def test_blind_zone_is_masked():
    img = np.zeros((512, 512), np.uint8)
    cv2.circle(img, (256, 256), 9, 255, -1)  # at the own ship, inside the 20 px blind zone
    cv2.circle(img, (256, 60), 9, 255, -1)  # ~250 px each: above the default minimum cluster size
    assert xpress_descriptor(img, blind_radius_px=20).cluster_count == 1
    assert xpress_descriptor(img, blind_radius_px=0).cluster_count == 2  # no blind zone: the own ship's echo counts


def _scene(rng: np.random.Generator, size: int = 1024, n: int = 60) -> np.ndarray:
    img = np.zeros((size, size), np.uint8)
    c = (size - 1) / 2
    for _ in range(n):
        r, phi = rng.uniform(0.1, 0.45) * size, rng.uniform(0, 2 * np.pi)
        x, y = int(c + r * np.cos(phi)), int(c + r * np.sin(phi))
        cv2.ellipse(img, (x, y), (int(rng.integers(3, 25)), int(rng.integers(2, 10))),
                    float(rng.uniform(0, 180)), 0, 360, 255, -1)
    return img


def _rotate(img: np.ndarray, angle_deg: float) -> np.ndarray:
    c = (img.shape[1] - 1) / 2.0
    m = cv2.getRotationMatrix2D((c, c), angle_deg, 1.0)
    return cv2.warpAffine(img, m, img.shape[::-1], flags=cv2.INTER_NEAREST)


def _cos(a: np.ndarray, b: np.ndarray) -> float:
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


@pytest.mark.parametrize("angle_deg", [37.0, 90.0, 211.0])
def test_descriptor_is_rotation_invariant_and_discriminative(angle_deg):
    rng = np.random.default_rng(1)
    img = _scene(rng)
    d0 = xpress_descriptor(img)
    d1 = xpress_descriptor(_rotate(img, angle_deg))
    assert d0.histogram.shape == (100,)  # the paper's default N
    assert _cos(d0.histogram, d1.histogram) > 0.99
    assert abs(d0.cluster_count - d1.cluster_count) <= 1
    other = xpress_descriptor(_scene(np.random.default_rng(2)))
    assert _cos(d0.histogram, other.histogram) < 0.95


def test_curve_histogram_of_a_circle_round_the_ship_fills_one_ring():
    # a circle about the own ship at range 300 px: every one of the 180 azimuth cells, one range bin
    size, n_az = 1024, 180
    hist = polar_curve_histogram(np.array([[511.5, 511.5, 300.0, 300.0, 0.3]]), size, 100, n_az)
    assert hist.shape == (100,)
    k = int(300.0 / (size / 2 / 100))  # bins of 5.12 px
    assert hist[k] == n_az and hist.sum() == n_az


def test_curve_histogram_of_a_radial_stick_counts_its_range_cells():
    # a degenerate ellipse (b = 0) along a bearing from range 100 to 400 px: both halves of the
    # outline run along the same one or two azimuth cells, so each range cell it crosses is counted
    size, n = 2048, 100
    per_bin = int(np.ceil(size / 2 / n))  # 11 range cells of 1024 / 1100 px per bin
    theta = np.deg2rad(33.0)
    centre = 1023.5 + 250.0 * np.array([np.cos(theta), np.sin(theta)])
    hist = polar_curve_histogram(np.array([[centre[0], centre[1], 150.0, 0.0, theta]]), size, n, 180)
    bin_px = size / 2 / n
    inner = np.arange(int(np.ceil(100 / bin_px)) + 1, int(400 / bin_px))  # bins fully inside [100, 400]
    np.testing.assert_array_equal(hist[inner], per_bin)
    assert hist[: int(100 / bin_px)].sum() == 0 and hist[int(400 / bin_px) + 1:].sum() == 0


def test_near_clusters_do_not_outweigh_far_ones_in_the_curve_histogram():
    # the same small blob 50 px and 800 px from the ship: the curve histogram weighs them alike
    # (polar cells crossed), the image histogram weighs every outline pixel 1/r (16x for the near one)
    size, n = 2048, 100
    c = (size - 1) / 2.0
    near, far = [c + 50.0, c], [c, c - 800.0]
    e = np.array([[*near, 3.0, 3.0, 0.0], [*far, 3.0, 3.0, 0.0]])
    bins = lambda r: slice(int((r - 6) / (size / 2 / n)), int((r + 6) / (size / 2 / n)) + 1)  # noqa: E731
    curve = polar_curve_histogram(e, size, n, 180)
    ratio_curve = curve[bins(50)].sum() / curve[bins(800)].sum()
    image = range_histogram(draw_ellipses(e, size), n)
    ratio_image = image[bins(50)].sum() / image[bins(800)].sum()
    assert 0.5 < ratio_curve < 3.0
    assert 10.0 < ratio_image < 25.0


def test_curve_histogram_in_batches_equals_one_pass(monkeypatch):
    import xpress_slam.place_recognition.xpress as xp

    rng = np.random.default_rng(0)
    e = np.column_stack([rng.uniform(200, 1800, 60), rng.uniform(200, 1800, 60), rng.uniform(1, 300, 60),
                         rng.uniform(0, 40, 60), rng.uniform(0, 3, 60)])
    e[:3, :2] = 1023.5 + rng.normal(0, 3, (3, 2))  # large outlines round the own ship: the most samples
    whole = polar_curve_histogram(e, 2048, 100, 180)
    monkeypatch.setattr(xp, "CURVE_BATCH_SAMPLES", 5000)
    np.testing.assert_array_equal(polar_curve_histogram(e, 2048, 100, 180), whole)
    assert whole.max() <= 180 * int(np.ceil(1024 / 100))  # never more cells than the range bin holds


def test_image_histogram_equals_the_azimuth_sum_of_a_fine_polar_transform():
    img = _scene(np.random.default_rng(4), 1024, 40)
    shaped = draw_ellipses(cluster_ellipses(binarize(img, 128), 4), 1024)
    closed = range_histogram(shaped, 50)
    per = int(np.ceil(512 / 50))
    polar = cartesian_to_polar(shaped, 1.0, n_azimuth=8192, n_range=per * 50, max_range_m=512.0)
    explicit = polar.sum(axis=0, dtype=np.float64).reshape(50, per).sum(axis=1)
    assert _cos(closed, explicit) > 0.999


def test_clutter_mask_drops_near_range_clutter_and_keeps_a_target_in_it():
    rng = np.random.default_rng(0)
    size = 1024
    c = (size - 1) / 2
    i = np.arange(size) - c
    r = np.hypot(i[:, None], i[None, :])
    # Rayleigh-like speckle whose mean falls with range: it crosses 128 often inside ~150 px only
    mean = 140.0 * np.exp(-r / 120.0)
    img = np.clip(rng.rayleigh(1.0, (size, size)) * mean, 0, 255).astype(np.uint8)
    cv2.circle(img, (int(c) + 60, int(c)), 4, 255, -1)  # a target inside the clutter
    cv2.circle(img, (int(c) + 400, int(c)), 4, 200, -1)  # one far out in clean water
    fixed = clutter_mask(img, 0.0, 128)
    adaptive = clutter_mask(img, 3.0, 128)
    near = r < 100
    assert fixed[near].mean() > 0.25  # the fixed threshold passes over a quarter of the clutter
    # median + 3 x (q75 - median) of Rayleigh clutter is its ~97th percentile: ~3 % pass
    assert adaptive[near].mean() < 0.05
    assert adaptive[int(c), int(c) + 60] == 1 and adaptive[int(c), int(c) + 400] == 1
    np.testing.assert_array_equal(adaptive[~(r < 300)], fixed[~(r < 300)])
    np.testing.assert_array_equal(fixed, (img >= 128).astype(np.uint8))


def test_prefilter_returns_exactly_the_frames_within_p():
    rng = np.random.default_rng(0)
    counts = rng.integers(0, 60, 900)
    index = ClusterCountIndex(tolerance=3, min_tail=50)
    for i, c in enumerate(counts):
        index.add(i, int(c), rng.normal(size=8).astype(np.float32))
        if i in (100, 400, 899):
            for q in (0, 17, 59, 70):
                for max_id in (None, i // 2):
                    expected = np.flatnonzero(np.abs(counts[: i + 1] - q) <= 3)
                    if max_id is not None:
                        expected = expected[expected <= max_id]
                    assert np.array_equal(index.candidates(q, max_id), expected)


def test_kdtree_and_brute_force_give_the_same_top_k():
    rng = np.random.default_rng(3)
    vecs = rng.random((3000, 20)).astype(np.float32)
    vecs /= np.linalg.norm(vecs, axis=1, keepdims=True)
    counts = rng.integers(0, 10, len(vecs))
    brute, tree = ClusterCountIndex(2, brute_force_max=10 ** 9), ClusterCountIndex(2, brute_force_max=0)
    for i in range(len(vecs)):
        brute.add(i, int(counts[i]), vecs[i])
        tree.add(i, int(counts[i]), vecs[i])
    for q in range(20):
        v = rng.random(20).astype(np.float32)
        v /= np.linalg.norm(v)
        for max_id in (None, 1500):
            ib, sb = brute.query(v, q % 10, k=5, max_id=max_id)
            it, st = tree.query(v, q % 10, k=5, max_id=max_id)
            assert np.array_equal(ib, it)
            np.testing.assert_allclose(sb, st, rtol=1e-5)
            # and they are the true best among the allowed candidates
            ok = np.abs(counts - q % 10) <= 2
            if max_id is not None:
                ok &= np.arange(len(vecs)) <= max_id
            assert np.isclose(sb[0], np.max(vecs[ok] @ v), rtol=1e-5)


def test_recognizer_finds_the_revisit_and_respects_max_id():
    rng = np.random.default_rng(5)
    scenes = [_scene(rng, 512, 30) for _ in range(6)]
    settings = RadarSettings(image_size_px=512, min_range_m=20.0)
    pr = make_place_recognizer("xpress", PlaceRecognitionConfig())
    for i, s in enumerate(scenes):
        pr.add(i, pr.describe(RadarFrame(i, s, settings)))
    q = pr.describe(RadarFrame(0, _rotate(scenes[3], 50.0), settings))
    best = pr.query(q, k=3)
    assert best[0].frame_id == 3 and best[0].score > 0.99 and best[0].yaw_rad is None
    assert all(best[i].score >= best[i + 1].score for i in range(len(best) - 1))
    assert all(m.frame_id <= 2 for m in pr.query(q, k=3, max_id=2))
