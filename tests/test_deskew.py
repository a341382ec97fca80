"""Deskewing a radar turn: points and images moved to the stamp's pose, a no-op without intra-scan motion."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from xpress_slam.config import load_config
from xpress_slam.geometry import se2, se2_params, transform_points
from xpress_slam.odometry import RadarOdometry
from xpress_slam.odometry.deskew import deskew_image, deskew_points, motion_per_turn, se2_exp_many, se2_log
from xpress_slam.radar.config import PointsConfig
from xpress_slam.radar import points
from xpress_slam.radar.points import points_from_polar, polar_image
from xpress_slam.simulation import ClutterConfig, RadarSensor, SensorConfig, Targets
from xpress_slam.types import RadarFrame, RadarSettings

MOTION = se2(20.0, 2.0, np.deg2rad(4.0))
"""Over one turn: 20 m ahead, 2 m to port, 4 degrees to port (8 m/s, 1.6 deg/s at 24 rpm)."""


def spoke_poses_in_stamp_frame(time_turns: np.ndarray, motion: np.ndarray = MOTION) -> np.ndarray:
    """(N, 3, 3) pose of the ship at each time (turns after the stamp) under constant velocity."""
    c, s, t = se2_exp_many(np.asarray(time_turns)[:, None] * se2_log(motion)[None, :])
    m = np.zeros((len(c), 3, 3))
    m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1] = c, -s, s, c
    m[:, :2, 2], m[:, 2, 2] = t, 1.0
    return m


def test_se2_log_inverts_the_exponential():
    for m in (MOTION, se2(3.0, -1.0, -0.7), se2(5.0, 0.0, 0.0)):
        c, s, t = se2_exp_many(se2_log(m)[None, :])
        assert np.allclose([c[0], s[0], *t[0]], [m[0, 0], m[1, 0], m[0, 2], m[1, 2]])
    assert np.allclose(motion_per_turn(se2(10.0, 1.0, 0.02), 1.25, 2.5), se2(10.0, 1.0, 0.02) @ se2(10.0, 1.0, 0.02))


@pytest.mark.parametrize("moment", ["start", "middle", "end"])
def test_points_seen_from_the_moving_ship_return_to_the_stamp_frame(moment):
    settings = RadarSettings(stamp_moment=moment)
    rng = np.random.default_rng(0)
    # what the spokes measured: a bearing (the spoke, clockwise from the bow) and a range, from the pose
    # the ship had when the antenna swept that spoke
    bearing, rng_m = rng.uniform(0.0, 2 * np.pi, 500), rng.uniform(100.0, 3000.0, 500)
    seen = np.stack([rng_m * np.cos(bearing), -rng_m * np.sin(bearing)], axis=-1)
    seen_from = spoke_poses_in_stamp_frame(settings.spoke_time_turns(bearing))
    truth = np.einsum("nij,nj->ni", seen_from[:, :2, :2], seen) + seen_from[:, :2, 2]  # in the stamp's frame
    assert np.abs(seen - truth).max() > 50.0  # the distortion is large (4 deg at 3 km)
    fixed = deskew_points(seen, settings.spoke_time_turns(bearing), MOTION)
    assert np.abs(fixed - truth).max() < 1e-6


def test_no_motion_deskews_nothing():
    pts = np.array([[1000.0, 5.0], [-200.0, 700.0]])
    assert np.allclose(deskew_points(pts, np.array([-0.5, 0.4]), np.eye(3)), pts)


CLEAN = dict(image_size_px=1024, resolution_m=3.25, max_range_m=1664.0, min_range_m=75.0, fluctuation=0.0,
             speckle=False, pulse_length_m=0.0, beam_width_deg=0.0)
STAMP_POSE = np.array([100.0, 50.0, 0.3])


def buoy_ring_frame(range_m: float = 1400.0) -> tuple[RadarFrame, np.ndarray]:
    """A frame of twelve buoys on a ring, rendered spoke by spoke from the ship moving by MOTION per turn;
    returns it with the buoys' vessel-frame positions at the stamp."""
    sensor = RadarSensor(SensorConfig(**CLEAN), ClutterConfig(sea_state=0.0), seed=1)
    rel = spoke_poses_in_stamp_frame(sensor.spoke_time_turns)
    poses = np.array([se2_params(se2(*STAMP_POSE) @ m) for m in rel])
    ang = np.deg2rad(np.arange(0.0, 360.0, 30.0) + 7.0)
    vessel = np.stack([range_m * np.cos(ang), -range_m * np.sin(ang)], axis=-1)
    world = transform_points(se2(*STAMP_POSE), vessel)
    n = len(world)
    targets = Targets(world[:, 0], world[:, 1], np.full(n, 2.0), np.full(n, 2.0), np.zeros(n), np.full(n, 8.0),
                      np.full(n, 30.0), ["buoy"] * n)
    image = sensor.render(poses, None, targets, np.random.default_rng(0))
    return RadarFrame(0, image, sensor.settings, 0), vessel


POINTS = PointsConfig(clutter_k=0.0, threshold=20, min_echo_azimuth_deg=0.0)


@pytest.fixture
def fine_points(monkeypatch) -> PointsConfig:
    """Every buoy's echo kept (single-bin echoes too) on a fine azimuth grid."""
    monkeypatch.setattr(points, "MIN_ECHO_BINS", 1)
    monkeypatch.setattr(points, "N_AZIMUTH", 2048)
    return POINTS


def buoy_errors(points: np.ndarray, vessel: np.ndarray) -> np.ndarray:
    """Distance from each buoy to the mean of the points within 60 m of where it is or was seen."""
    out = []
    for v in vessel:
        near = np.linalg.norm(points - v, axis=1) < 60.0
        assert near.any()
        out.append(np.linalg.norm(points[near].mean(axis=0) - v))
    return np.array(out)


def test_deskewing_a_rendered_turn_puts_the_buoys_back_where_they_are_at_the_stamp(fine_points):
    frame, vessel = buoy_ring_frame()
    seen, bearing = points_from_polar(*polar_image(frame, fine_points), fine_points, return_bearing=True)
    fixed = deskew_points(seen, frame.settings.spoke_time_turns(bearing), MOTION)
    raw_err, fixed_err = buoy_errors(seen, vessel), buoy_errors(fixed, vessel)
    assert raw_err.max() > 30.0  # the bow's buoys were swept 10 m behind, those abeam turned by 1-2 deg
    assert fixed_err.max() < 2.5 * frame.settings.resolution_m  # pixel and edge quantisation only
    # the image deskewed the same way gives the same answer
    image = deskew_image(frame.image, frame.settings, MOTION)
    again = points_from_polar(*polar_image(replace(frame, image=image), fine_points), fine_points)
    assert buoy_errors(again, vessel).max() < 2.5 * frame.settings.resolution_m


def test_odometry_deskew_is_a_no_op_on_images_without_intra_scan_motion(small_sequence):
    frames = [small_sequence[i] for i in range(8)]
    still = [replace(f, settings=replace(f.settings, intra_scan_motion=False)) for f in frames]
    steps = {}
    for deskew in (True, False):
        cfg = load_config(None, {"odometry": {"deskew": deskew}})
        odo = RadarOdometry(cfg.odometry, cfg.points)
        steps[deskew] = [odo.register_frame(f) for f in still]
    for a, b in zip(steps[True], steps[False]):
        assert np.array_equal(a.pose, b.pose) and np.array_equal(a.points, b.points)
    # on the same images saying they have intra-scan motion the deskew moves the points
    cfg = load_config()
    odo = RadarOdometry(cfg.odometry, cfg.points)
    moving = [replace(f, settings=replace(f.settings, intra_scan_motion=True)) for f in frames]
    moved = [odo.register_frame(f) for f in moving]
    assert not np.allclose(moved[-1].points, steps[False][-1].points)


def test_turns_without_intra_scan_motion_keep_their_points_as_seen(small_sequence):
    cfg = load_config()
    odo = RadarOdometry(cfg.odometry, cfg.points)
    for i in range(4):
        frame = small_sequence[i]
        frame = replace(frame, settings=replace(frame.settings, intra_scan_motion=False))
        step = odo.register_frame(frame)
        seen = points_from_polar(*polar_image(frame, cfg.points), cfg.points)
        assert step.motion_per_turn is None and np.array_equal(step.points, seen)


@pytest.fixture(scope="module")
def distorted(distorted_sequence):
    """The distorted turns and the true motion over each turn, centred on its stamp."""
    seq = distorted_sequence
    half = seq.period_s / 2.0
    true = []
    for i in range(len(seq)):
        t = (seq.stamps_ns[i] - seq.stamps_ns[0]) * 1e-9
        a, b = (se2(*p) for p in seq.motion.pose_at(np.array([max(t - half, 0.0), t + half])))
        true.append(np.linalg.inv(a) @ b)
    return seq, true


def motion_error(m: np.ndarray, truth: np.ndarray) -> tuple[float, float]:
    d = se2_params(np.linalg.inv(truth) @ m)
    return float(np.hypot(d[0], d[1])), float(abs(np.rad2deg(d[2])))


def test_each_point_is_placed_at_its_spokes_pose_by_the_guessed_motion(distorted):
    """A registered turn's points are those it saw, each moved by the motion over the turn it was placed by
    (``motion_per_turn``: the priors' guess), and that motion is near the true motion of the turn."""
    seq, true = distorted
    cfg = load_config()
    odo = RadarOdometry(cfg.odometry, cfg.points)
    steps = [odo.register_frame(seq[i]) for i in range(len(seq))]
    for i in (5, 9):
        frame = seq[i]
        seen, bearing = points_from_polar(*polar_image(frame, cfg.points), cfg.points, return_bearing=True)
        placed = deskew_points(seen, frame.settings.spoke_time_turns(bearing), steps[i].motion_per_turn)
        np.testing.assert_allclose(steps[i].points, placed, atol=1e-6)
    inner = [i for i in range(2, len(seq)) if not steps[i].degenerate]
    yaw_err = np.mean([motion_error(steps[i].motion_per_turn, true[i])[1] for i in inner])
    assert yaw_err < 2.0  # the ship turns up to 12 deg a turn here


def test_deskew_cuts_the_odometry_error_on_the_default_distorted_render(distorted_sequence_dir):
    """small_loop as the simulator renders it by default (each spoke from its own pose, the ship turning up
    to 12 deg a turn): without deskew the odometry's ATE is ~38 m, with it ~9 m (docs/intra_scan_motion.md)."""
    from xpress_slam.datasets import open_sequence
    from xpress_slam.evaluation.trajectory import evaluate_against_ground_truth
    from xpress_slam.odometry import run_odometry

    seq = open_sequence(distorted_sequence_dir)
    assert seq.settings.intra_scan_motion
    ate = {}
    for deskew in (True, False):
        cfg = load_config(None, {"odometry": {"deskew": deskew}})
        result = run_odometry(seq, cfg, keep_points=True)
        ate[deskew] = evaluate_against_ground_truth(result.trajectory, seq.ground_truth, cfg.evaluation).ate_rmse_m
        if deskew:  # every turn registered (without deskew some are judged too far off and bridged)
            assert len(result.points) == len(seq) and all(len(p) for p in result.points)
    assert ate[True] < 15.0 and ate[True] < 0.5 * ate[False]
