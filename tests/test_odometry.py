"""Radar odometry: known SE(2) steps recovered, the estimate moves as far as the ship, bad frames handled."""

from __future__ import annotations

import json
import logging
from dataclasses import replace

import cv2
import numpy as np
import pytest

from xpress_slam.config import load_config
from xpress_slam.datasets.moana import MoanaWriter
from xpress_slam.datasets.registry import open_sequence
from xpress_slam.geodesy import LocalFrame
from xpress_slam.geometry import relative_pose, se2, se2_params
from xpress_slam.odometry import OdometryConfig, RadarOdometry, run_odometry
from xpress_slam.radar.config import PointsConfig
from xpress_slam.types import GpsTrack, RadarFrame, RadarSettings, Trajectory

SETTINGS = RadarSettings(resolution_m=6.5, max_range_m=1664.0, min_range_m=75.0, image_size_px=512,
                         intra_scan_motion=False)
"""The frames here are rendered from one pose per turn (``render``), so they say they have no intra-scan
motion (deskewing is tested in test_deskew.py)."""
TURN_NS = 2_500_000_000


def make_world(seed: int = 0, extent_m: float = 6000.0, cell_m: float = 2.0) -> tuple[np.ndarray, float]:
    """A raster world (north up) with five islands and a few buoys; echo intensity 200-220."""
    rng = np.random.default_rng(seed)
    n = int(extent_m / cell_m)
    world = np.zeros((n, n), np.uint8)
    for cx, cy, r in [(600, 400, 250), (-500, 700, 180), (-300, -600, 300), (900, -500, 150), (100, 1300, 200)]:
        ang = np.sort(rng.uniform(0, 2 * np.pi, 14))
        rad = r * rng.uniform(0.6, 1.3, 14)
        px = np.stack([(cx + rad * np.cos(ang)) / cell_m + n / 2, n / 2 - (cy + rad * np.sin(ang)) / cell_m], -1)
        cv2.fillPoly(world, [np.round(px).astype(np.int32)], 200)
    for _ in range(25):
        x, y = rng.uniform(-1500, 1500, 2)
        cv2.circle(world, (int(x / cell_m + n / 2), int(n / 2 - y / cell_m)), 4, 220, -1)
    return world, cell_m


def render(world: np.ndarray, cell_m: float, pose: np.ndarray, settings: RadarSettings = SETTINGS,
           seed: int = 0) -> np.ndarray:
    """The heading-up frame seen from ``pose`` (world ENU SE(2)), with a little noise."""
    size, res, n = settings.image_size_px, settings.resolution_m, world.shape[0]
    c = (size - 1) / 2.0
    pix_to_vessel = np.array([[0, -res, c * res], [-res, 0, c * res], [0, 0, 1.0]])  # (col, row) -> (x, y)
    world_to_raster = np.array([[1 / cell_m, 0, n / 2], [0, -1 / cell_m, n / 2], [0, 0, 1.0]])
    m = world_to_raster @ pose @ pix_to_vessel
    img = cv2.warpAffine(world, m[:2], (size, size), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)
    noise = np.random.default_rng(seed).integers(0, 6, img.shape)
    return np.clip(img.astype(np.int16) + noise, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def world():
    return make_world()


def ship_poses(n: int, step=(15.0, 1.0), yaw_deg: float = 3.0, start=se2(0.0, 0.0, 0.3),
               zigzag: bool = True) -> list[np.ndarray]:
    """A ship yawing by yaw_deg per antenna turn (alternating sign when ``zigzag``), 15 m per turn."""
    poses = [start]
    for k in range(n - 1):
        sign = (-1) ** k if zigzag else 1.0
        poses.append(poses[-1] @ se2(step[0], step[1], np.deg2rad(yaw_deg) * sign))
    return poses


@pytest.mark.parametrize("step", [(15.0, 2.0, 3.0), (20.0, -3.0, -4.0), (0.0, 0.0, 5.0), (12.0, 0.0, 0.0)])
def test_known_step_recovered_within_a_pixel_and_a_tenth_of_a_degree(world, step):
    dx, dy, dyaw_deg = step
    p0 = se2(100.0, -50.0, 0.7)
    p1 = p0 @ se2(dx, dy, np.deg2rad(dyaw_deg))
    odo = RadarOdometry(OdometryConfig(), PointsConfig())
    s0 = odo.register_frame(RadarFrame(0, render(*world, p0, seed=1), SETTINGS, 0))
    s1 = odo.register_frame(RadarFrame(TURN_NS, render(*world, p1, seed=2), SETTINGS, 1))
    assert np.allclose(s0.pose, np.eye(3))
    est = se2_params(s1.pose)
    assert np.hypot(est[0] - dx, est[1] - dy) < SETTINGS.resolution_m
    assert abs(np.rad2deg(est[2]) - dyaw_deg) < 0.1
    if dyaw_deg:
        assert abs(np.rad2deg(s1.yaw_prior_rad) - dyaw_deg) < 1.0  # the prior alone is close (no velocity yet)


def test_estimate_moves_as_far_as_the_ship(world):
    poses = ship_poses(12)
    odo = RadarOdometry(OdometryConfig(), PointsConfig())
    est = [odo.register_frame(RadarFrame(k * TURN_NS, render(*world, p, seed=k), SETTINGS, k)).pose
           for k, p in enumerate(poses)]
    true_rel = [relative_pose(poses[0], p) for p in poses]
    true_len = sum(np.hypot(*relative_pose(a, b)[:2, 2]) for a, b in zip(true_rel, true_rel[1:]))
    est_len = sum(np.hypot(*relative_pose(a, b)[:2, 2]) for a, b in zip(est, est[1:]))
    assert true_len == pytest.approx(165.0, abs=1.0)
    assert est_len == pytest.approx(true_len, rel=0.03)
    end_err = se2_params(relative_pose(true_rel[-1], est[-1]))
    assert np.hypot(end_err[0], end_err[1]) < 2 * SETTINGS.resolution_m
    assert abs(np.rad2deg(end_err[2])) < 0.3


def test_frame_of_zeros_is_degenerate_and_keeps_constant_velocity(world, caplog):
    poses = ship_poses(5, yaw_deg=0.0)
    odo = RadarOdometry(OdometryConfig(), PointsConfig())
    steps = []
    for k, p in enumerate(poses):
        image = np.zeros((512, 512), np.uint8) if k == 3 else render(*world, p, seed=k)
        with caplog.at_level(logging.WARNING):
            steps.append(odo.register_frame(RadarFrame(k * TURN_NS, image, SETTINGS, k)))
    assert [s.degenerate for s in steps] == [False, False, False, True, False]
    assert odo.n_degenerate == 1
    assert any("constant-velocity" in r.message and "flat image" in r.message for r in caplog.records)
    assert steps[3].bridged.startswith("flat image") and len(steps[3].points) == 0
    # the bridged pose is the previous motion repeated, and the next turn registers across the gap
    delta = [relative_pose(a.pose, b.pose) for a, b in zip(steps, steps[1:])]
    assert np.allclose(delta[2], delta[1], atol=1e-9)
    assert np.hypot(*se2_params(relative_pose(steps[2].pose, steps[4].pose))[:2]) == pytest.approx(
        2 * np.hypot(15.0, 1.0), abs=SETTINGS.resolution_m)


def test_register_missing_predicts_and_counts(world):
    poses = ship_poses(4, yaw_deg=0.0)
    odo = RadarOdometry(OdometryConfig(), PointsConfig())
    s0 = odo.register_frame(RadarFrame(0, render(*world, poses[0]), SETTINGS, 0))
    s1 = odo.register_frame(RadarFrame(TURN_NS, render(*world, poses[1]), SETTINGS, 1))
    predicted = odo.register_missing(2 * TURN_NS, 2)
    assert odo.n_missing == 1 and predicted.bridged == "missing"
    assert np.allclose(predicted.pose, s1.pose @ relative_pose(s0.pose, s1.pose), atol=1e-6)
    s3 = odo.register_frame(RadarFrame(3 * TURN_NS, render(*world, poses[3]), SETTINGS, 3))
    true3 = relative_pose(poses[0], poses[3])
    assert np.hypot(*(se2_params(s3.pose)[:2] - se2_params(true3)[:2])) < SETTINGS.resolution_m


def write_synthetic_sequence(root, world, n_frames: int = 10, corrupt: int | None = None):
    """A MOANA-layout sequence of the synthetic world with GPS and true poses (ENU about an origin).

    The ship turns steadily (4 deg per turn): on a near-straight track evo's 3-D Umeyama may mirror
    the plane (a rotation by pi about an in-plane axis), which SE(2) alignment rightly cannot.
    """
    origin = (35.06, 129.06)
    poses = ship_poses(n_frames, yaw_deg=4.0, start=se2(-200.0, -300.0, 0.9), zigzag=False)
    stamps = 1_690_000_000_000_000_000 + np.arange(n_frames, dtype=np.int64) * TURN_NS
    w = MoanaWriter(root)
    for k, (t, p) in enumerate(zip(stamps, poses)):
        w.add_frame(int(t), render(*world, p, seed=k))
    truth = Trajectory.from_matrices(stamps, np.array(poses), frame="enu")
    lat, lon = LocalFrame(*origin).to_geodetic(truth.x, truth.y)
    gps = GpsTrack(stamps, lat, lon, np.zeros(n_frames))
    w.finish(SETTINGS, gps=gps, ground_truth=truth, geodetic_origin=origin)
    if corrupt is not None:
        (root / "sensor_data" / "X_band_radar" / f"{stamps[corrupt]}.png").write_bytes(b"not a png")
    return root, truth


def test_run_odometry_skips_a_corrupt_frame_and_keeps_its_slot(tmp_path, world):
    root, truth = write_synthetic_sequence(tmp_path / "synthetic", world, n_frames=8, corrupt=4)
    seq = open_sequence(root)
    cfg = load_config()
    calls = []
    result = run_odometry(seq, cfg, progress=calls.append)
    assert len(calls) == 8
    assert result.n_skipped == 1 and result.skipped[4] and result.skipped.sum() == 1
    assert len(result.trajectory) == 8
    assert np.array_equal(result.trajectory.stamps_ns, truth.stamps_ns)
    true_rel = Trajectory.from_matrices(truth.stamps_ns, relative_pose(truth.se2()[0], truth.se2()))
    err = np.hypot(result.trajectory.x - true_rel.x, result.trajectory.y - true_rel.y)
    assert err[-1] < 2 * SETTINGS.resolution_m
    assert set(result.timings_ms) == {"points", "priors", "registration", "total"}
    assert len(result.timings_ms["total"]) == 7


def test_cli_odometry_writes_a_run_folder_evo_agrees(tmp_path, world):
    from evo.core import metrics as evo_metrics
    from evo.core import sync
    from evo.tools import file_interface

    from xpress_slam.cli.app import main

    root, _ = write_synthetic_sequence(tmp_path / "synthetic", world, n_frames=10)
    out = tmp_path / "results"
    cfg = tmp_path / "short_segments.yaml"
    cfg.write_text("evaluation:\n  segment_lengths_m: [50.0, 100.0]\n")
    assert main(["odometry", str(root), "--out", str(out), "--config", str(cfg)]) == 0
    run = out / "synthetic" / "odometry" / "latest"
    for name in ("odometry.tum", "odometry.kitti", "odometry_times.txt", "gps_reference.tum",
                 "gps_reference_enu.tum", "odometry_enu.tum", "ground_truth.tum", "metrics.json",
                 "config.yaml", "trajectory.png", "error_over_distance.png"):
        assert (run / name).is_file(), name
    data = json.loads((run / "metrics.json").read_text())
    ours = data["evaluation"]["gps"]["ate_by_alignment"]["umeyama"]["rmse_m"]
    ref = file_interface.read_tum_trajectory_file(str(run / "gps_reference_enu.tum"))
    est = file_interface.read_tum_trajectory_file(str(run / "odometry.tum"))
    ref, est = sync.associate_trajectories(ref, est)
    est.align(ref, correct_scale=False)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    assert ape.get_statistic(evo_metrics.StatisticsType.rmse) == pytest.approx(ours, abs=1e-6)
    assert data["odometry"]["n_frames"] == 10
    assert [s["length_m"] for s in data["evaluation"]["gps"]["segments"]] == [50.0, 100.0]
    assert 0.0 < data["evaluation"]["ground_truth"]["drift_pct"] < 5.0
    # a second run never overwrites the first
    assert main(["odometry", str(root), "--out", str(out), "--max-frames", "4"]) == 0
    runs = [p for p in (out / "synthetic" / "odometry").iterdir() if p.is_dir() and not p.is_symlink()]
    assert len(runs) == 2


def test_simulated_loop_moves_as_far_as_the_ship_with_small_drift(small_sequence):
    """The simulator's small_loop (80 frames of 512 px, sea clutter, anchored and moving vessels)."""
    from xpress_slam.evaluation.trajectory import default_origin, evaluate_against_ground_truth, evaluate_trajectory

    cfg = load_config()
    result = run_odometry(small_sequence, cfg)
    truth = small_sequence.ground_truth
    assert result.n_degenerate == 0 and result.n_skipped == 0
    true_len = truth.path_length_m()[-1]
    assert true_len > 1000.0
    assert result.trajectory.path_length_m()[-1] == pytest.approx(true_len, rel=0.03)
    m = evaluate_against_ground_truth(result.trajectory, truth, cfg.evaluation)
    assert m.drift_pct < 4.0 and m.ate_rmse_m < 15.0
    g = evaluate_trajectory(result.trajectory, small_sequence.gps,
                            default_origin(small_sequence.gps, small_sequence.geodetic_origin), cfg.evaluation)
    assert g.n_frames_used >= len(truth) - 2 and g.n_frames_used + g.n_frames_without_gps == len(truth)
    assert g.drift_pct < 5.0


def _jumping_run(world, config: OdometryConfig, n: int = 9, jump_from: int = 6, jump_to: int | None = 7):
    """A ship moving 15 m per turn straight on; the frames in [jump_from, jump_to) (to the end: None) are seen
    from a pose turned 40 deg more, as a registration lost in clutter would place them."""
    poses = ship_poses(n, yaw_deg=0.0)
    odo = RadarOdometry(config, PointsConfig())
    est = []
    for k, p in enumerate(poses):
        jumped = k >= jump_from and (jump_to is None or k < jump_to)
        seen = p @ se2(0.0, 0.0, np.deg2rad(40.0)) if jumped else p
        est.append(odo.register_frame(RadarFrame(k * TURN_NS, render(*world, seen, seed=k), SETTINGS, k)).pose)
    return odo, [relative_pose(poses[0], p) for p in poses], est


def test_a_sharp_manoeuvre_the_image_priors_see_is_believed(world):
    """A turn seen from a pose turned 40 deg more than the constant-velocity prediction (a hairpin's apex): the
    polar correlation sees the turn, so the registration is believed, not bridged."""
    odo, true_rel, est = _jumping_run(world, OdometryConfig())
    assert odo.n_degenerate == 0
    assert abs(np.rad2deg(se2_params(relative_pose(est[5], est[6]))[2]) - 40.0) < 2.0


def test_jumps_in_a_row_end_after_max_jumps_in_row():
    from xpress_slam.odometry.turn_judge import MAX_JUMPS_IN_ROW, MIN_HISTORY_TURNS, TurnJudge

    judge = TurnJudge()
    far, near = se2(0.0, 0.0, np.deg2rad(30.0)), se2(5.0, 1.0, np.deg2rad(1.0))
    for _ in range(MIN_HISTORY_TURNS):  # the motion model is judged by once it rests on a few good turns
        assert judge.judge_registration(500, 400, near, np.eye(3), 1.0) is None
    verdicts = [judge.judge_registration(500, 400, far, np.eye(3), 1.0, np.eye(3)) is not None for _ in range(5)]
    assert verdicts == [True] * MAX_JUMPS_IN_ROW + [False, True]  # then the ship's own motion is believed
    assert judge.judge_registration(500, 400, far, np.eye(3), 1.0, far) is None  # the image priors saw the turn
    assert judge.judge_registration(500, 400, far, None, 1.0) is None  # no motion model: nothing to judge by
    # across a gap of 3 turns the ship may be 3 times as far from the prediction
    assert judge.judge_registration(500, 400, se2(60.0, 0.0, 0.0), np.eye(3), 3.0) is None


class _WithBadTurn:
    """A sequence whose turn ``index`` shows ``image`` instead of the scene."""

    def __init__(self, sequence, index: int, image_of):
        self._sequence, self.index, self.image_of = sequence, index, image_of

    def __getattr__(self, name):
        return getattr(self._sequence, name)

    def __len__(self) -> int:
        return len(self._sequence)

    def __getitem__(self, i: int):
        frame = self._sequence[i]
        return replace(frame, image=self.image_of(frame.image)) if i % len(self) == self.index else frame


@pytest.mark.parametrize("kind", ["white", "noise"])
def test_one_bad_turn_is_bridged_named_and_costs_no_accuracy(small_sequence, kind):
    """A white (saturated) or noise turn in mid-sequence is bridged like a missing one: named with its reason,
    never the next turn's prior, and the trajectory stays as good as the clean run's (issue: 641-2404 m)."""
    from xpress_slam.evaluation.trajectory import evaluate_against_ground_truth

    cfg = load_config()
    images = {"white": lambda im: np.full_like(im, 255),
              "noise": lambda im: np.random.default_rng(0).integers(0, 256, im.shape, dtype=np.uint8)}
    clean = run_odometry(small_sequence, cfg)
    bad = run_odometry(_WithBadTurn(small_sequence, 40, images[kind]), cfg)
    assert [i for i, _, _ in bad.bridged] == [40] and bad.degenerate[40] and bad.n_degenerate == 1
    truth = small_sequence.ground_truth
    ate = [evaluate_against_ground_truth(r.trajectory, truth, cfg.evaluation).ate_rmse_m for r in (clean, bad)]
    assert ate[1] <= 1.1 * ate[0]
