"""Point extraction: echoes at known places give points at the known places; gates, detectors, polarity."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from xpress_slam.radar.config import PointsConfig
from xpress_slam.radar import points
from xpress_slam.radar.points import extract_points, voxel_subsample
from xpress_slam.types import RadarFrame, RadarSettings

SETTINGS = RadarSettings(resolution_m=4.0, max_range_m=1024.0, min_range_m=75.0, image_size_px=512)


def polar_grid(settings: RadarSettings = SETTINGS) -> tuple[np.ndarray, np.ndarray]:
    """Range (m) and radar bearing (deg clockwise from the bow) of every pixel centre."""
    size, res = settings.image_size_px, settings.resolution_m
    c = (size - 1) / 2.0
    idx = np.arange(size)
    fwd = (c - idx)[:, None] * res
    stbd = (idx - c)[None, :] * res
    return np.hypot(fwd, stbd), np.rad2deg(np.arctan2(stbd, fwd)) % 360.0


def sector(r0: float, r1: float, b0: float, b1: float, value: int = 200, image=None) -> np.ndarray:
    """An echo filling ranges [r0, r1) m and bearings [b0, b1) deg (clockwise from the bow)."""
    rng, brg = polar_grid()
    image = np.zeros(rng.shape, np.uint8) if image is None else image
    image[(rng >= r0) & (rng < r1) & (brg >= b0) & (brg < b1)] = value
    return image


def frame(image: np.ndarray, settings: RadarSettings = SETTINGS) -> RadarFrame:
    return RadarFrame(0, image, settings, 0)


def range_bearing(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.hypot(points[:, 0], points[:, 1]), np.rad2deg(np.arctan2(-points[:, 1], points[:, 0])) % 360.0


def test_leading_edge_of_a_known_echo_on_the_starboard_bow():
    pts = extract_points(frame(sector(600.0, 680.0, 30.0, 40.0)), PointsConfig())
    assert pts.dtype == np.float64 and pts.shape[1] == 2
    assert len(pts) >= 20  # ~10 deg of 1024 azimuths
    rng, brg = range_bearing(pts)
    # the near face, not the smear (a few points may sit on the pixel-jagged side faces)
    assert np.mean(np.abs(rng - 600.0) < SETTINGS.resolution_m) > 0.9
    assert np.median(np.abs(rng - 600.0)) < 0.5 * SETTINGS.resolution_m
    assert np.all((brg > 29.5) & (brg < 40.5))
    assert np.all(pts[:, 0] > 0) and np.all(pts[:, 1] < 0)  # ahead and to starboard (y is port)


def test_range_offset_moves_every_edge_towards_the_ship_along_its_bearing():
    image = sector(600.0, 680.0, 30.0, 40.0)
    plain = extract_points(frame(image), PointsConfig())
    moved = extract_points(frame(image), PointsConfig(range_offset_m=12.0))
    r0, b0 = range_bearing(plain)
    r1, b1 = range_bearing(moved)
    np.testing.assert_allclose(r1, r0 - 12.0, atol=1e-9)
    np.testing.assert_allclose(b1, b0, atol=1e-9)


def test_range_offset_defaults_to_half_the_radars_pulse_length():
    from dataclasses import replace

    image = sector(600.0, 680.0, 30.0, 40.0)
    plain = range_bearing(extract_points(frame(image), PointsConfig()))[0]  # SETTINGS: pulse unknown
    pulsed = RadarFrame(0, image, replace(SETTINGS, pulse_length_m=22.0), 0)
    np.testing.assert_allclose(range_bearing(extract_points(pulsed, PointsConfig()))[0], plain - 11.0, atol=1e-9)
    np.testing.assert_allclose(range_bearing(extract_points(pulsed, PointsConfig(range_offset_m=0.0)))[0], plain,
                               atol=1e-9)


def test_k_nearest_edges_per_azimuth_and_echo_behind_echo():
    image = sector(300.0, 340.0, 100.0, 110.0)
    sector(500.0, 540.0, 100.0, 110.0, image=image)
    pts = extract_points(frame(image), PointsConfig(k_per_azimuth=1))
    rng, _ = range_bearing(pts)
    assert np.mean(np.abs(rng - 300.0) < SETTINGS.resolution_m) > 0.9
    assert not np.any(np.abs(rng - 500.0) < SETTINGS.resolution_m)  # only the nearest edge
    pts2 = extract_points(frame(image), PointsConfig(k_per_azimuth=2))
    rng2, _ = range_bearing(pts2)
    assert np.sum(np.abs(rng2 - 500.0) < SETTINGS.resolution_m) > 0.8 * len(pts)


def test_blind_zone_and_max_range_are_gated():
    image = sector(40.0, 140.0, 0.0, 360.0)  # starts inside the blind zone: no false edge at 75 m
    image = sector(900.0, 960.0, 0.0, 360.0, image=image)  # beyond max_range_m below
    assert len(extract_points(frame(image, replace(SETTINGS, max_range_m=800.0)), PointsConfig())) == 0
    far = extract_points(frame(image), PointsConfig())
    rng, brg = range_bearing(far)
    assert len(far) >= 1000 and np.all(np.abs(rng - 900.0) < SETTINGS.resolution_m)


def test_single_bin_speckle_is_rejected(monkeypatch):
    rng_gen = np.random.default_rng(0)
    image = np.zeros((512, 512), np.uint8)
    r, c = rng_gen.integers(100, 412, (2, 300))
    image[r, c] = 255
    image = sector(400.0, 440.0, 180.0, 190.0, image=image)
    monkeypatch.setattr(points, "MIN_ECHO_BINS", 3)
    pts = extract_points(frame(image), PointsConfig())
    rng, brg = range_bearing(pts)
    good = (np.abs(rng - 400.0) < SETTINGS.resolution_m) & (brg > 179.5) & (brg < 190.5)
    assert good.mean() > 0.9


def test_k_strongest_returns_the_brightest_bins():
    image = sector(200.0, 260.0, 60.0, 70.0, value=120)
    image = sector(230.0, 234.0, 60.0, 70.0, value=250, image=image)  # a bright core
    pts = extract_points(frame(image), PointsConfig(detector="k_strongest", k_per_azimuth=1, threshold=100))
    rng, _ = range_bearing(pts)
    assert len(pts) > 10 and np.all(np.abs(rng - 232.0) < 2 * SETTINGS.resolution_m)


def test_cfar_finds_a_target_on_clutter_a_fixed_threshold_cannot(monkeypatch):
    rng, _ = polar_grid()
    clutter = np.clip(220.0 * np.exp(-(rng - 75.0) / 250.0), 0, 255)  # strong near, fading with range
    noise = np.random.default_rng(1).uniform(0.9, 1.1, rng.shape)
    image = (clutter * noise).astype(np.uint8)
    image = np.maximum(image, sector(350.0, 380.0, 300.0, 310.0, value=250))
    monkeypatch.setattr(points, "CFAR_SCALE", 1.8)
    cfg = PointsConfig(detector="cfar", threshold=20.0, k_per_azimuth=1)
    pts = extract_points(frame(image), cfg)
    r, b = range_bearing(pts)
    on_target = (np.abs(r - 350.0) < 2 * SETTINGS.resolution_m) & (b > 299.5) & (b < 310.5)
    assert on_target.sum() >= 20 and on_target.mean() > 0.9
    fixed = extract_points(frame(image), PointsConfig(threshold=20.0, k_per_azimuth=1, clutter_k=0.0))
    r2, b2 = range_bearing(fixed)
    on_target2 = (np.abs(r2 - 350.0) < 2 * SETTINGS.resolution_m) & (b2 > 299.5) & (b2 < 310.5)
    assert on_target2.sum() == 0  # inside the clutter a fixed threshold sees no edge
    # the leading-edge detector's clutter threshold (robust statistics over azimuth) finds it too
    adaptive = extract_points(frame(image), PointsConfig(threshold=20.0, k_per_azimuth=1, clutter_k=3.0))
    r3, b3 = range_bearing(adaptive)
    on_target3 = (np.abs(r3 - 350.0) < 2 * SETTINGS.resolution_m) & (b3 > 299.5) & (b3 < 310.5)
    assert on_target3.sum() >= 20 and on_target3.mean() > 0.7


def test_frame_of_zeros_gives_no_points_and_bad_shapes_raise():
    assert extract_points(frame(np.zeros((512, 512), np.uint8)), PointsConfig()).shape == (0, 2)
    with pytest.raises(ValueError, match="square"):
        extract_points(RadarFrame(0, np.zeros((512, 300), np.uint8), SETTINGS, 7), PointsConfig())


def test_voxel_subsample_keeps_one_point_per_voxel():
    pts = np.array([[0.1, 0.1], [0.9, 0.2], [1.1, 0.1], [-0.1, 0.0], [5.0, 5.0]])
    out = voxel_subsample(pts, 1.0)
    assert out.tolist() == [[0.1, 0.1], [1.1, 0.1], [-0.1, 0.0], [5.0, 5.0]]
    out = voxel_subsample(extract_points(frame(sector(600.0, 680.0, 0.0, 360.0)), PointsConfig()), 50.0)
    cells = np.floor(out / 50.0)
    assert len(np.unique(cells, axis=0)) == len(out)
