"""Loop verification: the yaw guess recovers a known rotation, ICP recovers a known relative pose (also
of a pass 300 m away with the odometry far off), a candidate from a different place, a straight coast
and an implausible correction are rejected; a persistent local map keeps the land and drops sea spikes,
so a loop in a rough sea passes the overlap gate."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from xpress_slam.backend.config import VerificationConfig
from xpress_slam.backend import verification
from xpress_slam.backend.verification import (MIN_CONSTRAINT_RATIO, POLAR_N_AZIMUTH, POLAR_N_RANGE, KeyframeData,
                                              LoopVerifier, persistent_points, translation_search, yaw_hypotheses)
from xpress_slam.geometry import relative_pose, se2, se2_inverse, se2_params, transform_points
from xpress_slam.radar.polar import frame_polar
from xpress_slam.types import RadarFrame, RadarSettings, vessel_to_pixel

SETTINGS = RadarSettings(resolution_m=6.5, max_range_m=1650.0, min_range_m=40.0, image_size_px=512)


def archipelago(seed: int, n_islands: int = 14, extent_m: float = 1500.0) -> np.ndarray:
    """World points on the irregular coastlines of random islands (metres, ENU)."""
    rng = np.random.default_rng(seed)
    pts = []
    for _ in range(n_islands):
        centre = rng.uniform(-extent_m, extent_m, 2)
        if np.hypot(*centre) < 300:
            continue
        radius = rng.uniform(40, 160)
        theta = np.linspace(0, 2 * np.pi, int(2 * np.pi * radius / 5), endpoint=False)
        wobble = 1 + 0.25 * np.sin(3 * theta + rng.uniform(0, 6)) + 0.1 * np.sin(7 * theta + rng.uniform(0, 6))
        pts.append(centre + (radius * wobble)[:, None] * np.stack([np.cos(theta), np.sin(theta)], 1))
    return np.concatenate(pts)


def scan(world: np.ndarray, pose: np.ndarray, seed: int, settings: RadarSettings = SETTINGS,
         n_clutter: int = 0) -> tuple[RadarFrame, np.ndarray]:
    """What a radar at ``pose`` sees: a heading-up frame and the vessel-frame points (noisy, some lost);
    ``n_clutter`` sea spikes besides, at random 100-700 m from the ship (each turn its own)."""
    rng = np.random.default_rng(seed)
    local = transform_points(se2_inverse(pose), world)
    r = np.hypot(local[:, 0], local[:, 1])
    keep = (r > settings.min_range_m) & (r < settings.max_range_m) & (rng.random(len(local)) > 0.2)
    pts = local[keep] + rng.normal(0, 1.0, (keep.sum(), 2))
    spike_r, spike_a = np.sqrt(rng.uniform(100.0**2, 700.0**2, n_clutter)), rng.uniform(0, 2 * np.pi, n_clutter)
    pts = np.concatenate([pts, spike_r[:, None] * np.stack([np.cos(spike_a), np.sin(spike_a)], 1)])
    size = settings.image_size_px
    image = np.zeros((size, size), np.uint8)
    rows, cols = vessel_to_pixel(pts, settings)
    ok = (rows >= 0) & (rows < size) & (cols >= 0) & (cols < size)
    image[rows[ok].astype(int), cols[ok].astype(int)] = 255
    image = cv2.dilate(image, np.ones((3, 3), np.uint8))
    return RadarFrame(0, image, settings), pts


def keyframe(frame_id: int, frame: RadarFrame, pts: np.ndarray, cfg: VerificationConfig) -> KeyframeData:
    return KeyframeData(frame_id, pts, frame_polar(frame, POLAR_N_AZIMUTH, POLAR_N_RANGE)[0],
                        SETTINGS.resolution_m)


CFG = VerificationConfig()
WORLD = archipelago(1)
POSE_A = se2(100.0, -50.0, np.deg2rad(20.0))


@pytest.mark.parametrize("dx, dy, tol_deg", [(0.0, 0.0, 0.5), (30.0, 25.0, 3.0)])
def test_yaw_hypothesis_recovers_known_rotation(dx, dy, tol_deg):
    """Exact in place; a few degrees of parallax when the ship is tens of metres off (ICP fixes that)."""
    pose_b = POSE_A @ se2(dx, dy, np.deg2rad(37.0))
    fa, _ = scan(WORLD, POSE_A, 0)
    fb, _ = scan(WORLD, pose_b, 1)
    ka, kb = keyframe(0, fa, np.zeros((0, 2)), CFG), keyframe(1, fb, np.zeros((0, 2)), CFG)
    hyps = yaw_hypotheses(ka.azimuth_spectrum(), kb.azimuth_spectrum(), POLAR_N_AZIMUTH, 3)
    assert len(hyps) == 3
    assert np.rad2deg(hyps[0][0]) == pytest.approx(37.0, abs=tol_deg)
    assert hyps[0][1] > hyps[1][1]
    assert all(abs(np.rad2deg(h[0]) - 37.0) > 9.0 for h in hyps[1:])


def test_translation_search_finds_known_shift():
    rng = np.random.default_rng(3)
    target = rng.uniform(-1000, 1000, (3000, 2))
    shift = np.array([-72.0, 41.0])
    t, score = translation_search(target, target - shift, 120.0, 10.0)
    assert np.abs(t - shift).max() <= 10.0
    assert score > 0.9


@pytest.mark.parametrize("dx, dy, dyaw_deg", [(30.0, -25.0, 37.0), (-28.0, 18.0, -150.0)])
def test_icp_verification_recovers_relative_pose(dx, dy, dyaw_deg):
    true_rel = se2(dx, dy, np.deg2rad(dyaw_deg))
    pose_b = POSE_A @ true_rel
    fa, pa = scan(WORLD, POSE_A, 0)
    fb, pb = scan(WORLD, pose_b, 1)
    verifier = LoopVerifier(CFG)
    drifted = true_rel @ se2(25.0, -10.0, np.deg2rad(3.0))  # what a drifting odometry believes
    res = verifier.verify(keyframe(0, fa, pa, CFG), keyframe(1, fb, pb, CFG), drifted, travelled_m=2000.0)
    assert res.accepted, res.reason
    err = se2_params(relative_pose(true_rel, res.relative))
    assert np.hypot(err[0], err[1]) < 2.0
    assert abs(np.rad2deg(err[2])) < 0.3
    assert res.inlier_ratio > 0.7
    assert res.correction_m == pytest.approx(np.hypot(25.0, -10.0), abs=3.0)


@pytest.mark.parametrize("bearing_deg, yaw_deg", [(40.0, -60.0), (145.0, 25.0), (-70.0, 120.0)])
def test_far_revisit_is_accepted_with_its_true_pose(bearing_deg, yaw_deg):
    """Passes 300 m apart, the odometry 180 m and 3 deg off: the wide translation search (around the
    odometry's heading; the polar yaw is biased by parallax this far apart) finds the offset, ICP the
    pose, and no gate cares how far apart the passes are."""
    b = np.deg2rad(bearing_deg)
    true_rel = se2(300.0 * np.cos(b), 300.0 * np.sin(b), np.deg2rad(yaw_deg))
    fa, pa = scan(WORLD, POSE_A, 0)
    fb, pb = scan(WORLD, POSE_A @ true_rel, 1)
    drifted = true_rel @ se2(150.0, -100.0, np.deg2rad(3.0))
    assert np.hypot(*(drifted[:2, 2] - true_rel[:2, 2])) > 150.0  # far outside ICP's basin
    res = LoopVerifier(CFG).verify(keyframe(0, fa, pa, CFG), keyframe(1, fb, pb, CFG), drifted, travelled_m=5000.0)
    assert res.accepted, res.reason
    assert res.hypothesis != "odometry"  # the raw odometry guess is too far off to win
    err = se2_params(relative_pose(true_rel, res.relative))
    assert np.hypot(err[0], err[1]) < 2.0
    assert abs(np.rad2deg(err[2])) < 0.3


def test_far_revisit_is_rejected_only_under_the_opt_in_distance_cap():
    true_rel = se2(90.0, 20.0, 0.4)
    fa, pa = scan(WORLD, POSE_A, 0)
    fb, pb = scan(WORLD, POSE_A @ true_rel, 1)
    cfg = CFG.model_copy(update={"max_loop_distance_m": 40.0})
    res = LoopVerifier(cfg).verify(keyframe(0, fa, pa, cfg), keyframe(1, fb, pb, cfg), true_rel, 1000.0)
    assert not res.accepted and res.gate == "too far apart"
    assert np.hypot(*(res.relative[:2, 2] - true_rel[:2, 2])) < 3.0
    assert LoopVerifier(CFG).verify(keyframe(0, fa, pa, CFG), keyframe(1, fb, pb, CFG), true_rel, 1000.0).accepted


def test_a_straight_coast_alone_is_rejected_as_degenerate():
    """Two scans of one straight, featureless shore: any shift along it fits, so the conditioning gate
    rejects the loop however good the overlap and residual are."""
    rng = np.random.default_rng(5)
    x = np.arange(-1500.0, 1500.0, 4.0)
    coast = np.stack([x, np.full_like(x, 400.0)], axis=1)
    fa, pa = scan(coast, POSE_A, 0)
    true_rel = se2(60.0, 0.0, 0.0)
    fb, pb = scan(coast, POSE_A @ true_rel, 1)
    res = LoopVerifier(CFG).verify(keyframe(0, fa, pa + rng.normal(0, 0.1, pa.shape), CFG),
                                   keyframe(1, fb, pb, CFG), true_rel, 1000.0)
    assert not res.accepted
    assert res.gate in ("degenerate", "ambiguous"), res.reason
    assert res.constraint_ratio < MIN_CONSTRAINT_RATIO
    # its covariance says so too: the along-shore offset (the world's x, turned into the candidate's
    # frame by POSE_A's 20 deg) is barely known (only the noise of the normals informs it), the offset
    # across the shore pinned
    along = POSE_A[:2, :2].T @ np.array([1.0, 0.0])
    across = POSE_A[:2, :2].T @ np.array([0.0, 1.0])
    cov = res.relative[:2, :2] @ res.covariance[:2, :2] @ res.relative[:2, :2].T  # in the candidate's frame
    assert along @ cov @ along > 10.0 ** 2
    assert along @ cov @ along > 100 * (across @ cov @ across)
    assert across @ cov @ across < 2.0 ** 2


def test_a_verified_loop_carries_a_covariance_that_covers_its_error():
    """Pairs of scans of the archipelago: each verified pose's error is within a few of its sigmas, and
    the covariance is neither singular nor absurd."""
    d2 = []
    for seed, (dx, dy, yaw) in enumerate([(30.0, -25.0, 37.0), (-20.0, 40.0, -80.0), (60.0, 10.0, 150.0)]):
        true_rel = se2(dx, dy, np.deg2rad(yaw))
        fa, pa = scan(WORLD, POSE_A, 2 * seed)
        fb, pb = scan(WORLD, POSE_A @ true_rel, 2 * seed + 1)
        res = LoopVerifier(CFG).verify(keyframe(0, fa, pa, CFG), keyframe(1, fb, pb, CFG), true_rel, 1000.0)
        assert res.accepted, res.reason
        assert np.all(np.linalg.eigvalsh(res.covariance) > 0)
        assert 0.05 < res.sigma_m < 10.0
        err = se2_params(relative_pose(true_rel, res.relative))
        d2.append(float(err @ np.linalg.solve(res.covariance, err)))
    assert max(d2) < 3 * 11.3  # the 99 % chi-square bound of 3 dof, with room for the scan's simplicity


def test_candidate_from_a_different_place_is_rejected():
    other = archipelago(2)
    fa, pa = scan(WORLD, POSE_A, 0)
    fb, pb = scan(other, POSE_A @ se2(10.0, 5.0, 0.3), 1)
    res = LoopVerifier(CFG).verify(keyframe(0, fa, pa, CFG), keyframe(1, fb, pb, CFG), se2(10.0, 5.0, 0.3), 500.0)
    assert not res.accepted
    assert "overlap" in res.reason  # rejected before ICP (coarse) or after it
    assert res.inlier_ratio < CFG.min_inlier_ratio


def test_implausible_correction_is_rejected(monkeypatch):
    true_rel = se2(30.0, 0.0, 0.2)
    fa, pa = scan(WORLD, POSE_A, 0)
    fb, pb = scan(WORLD, POSE_A @ true_rel, 1)
    # the odometry says the ship was 400 m away after only 100 m travelled: cannot be this place
    odom = true_rel @ se2(400.0, 0.0, 0.0)
    monkeypatch.setattr(verification, "USE_ODOMETRY_GUESS", False)
    res = LoopVerifier(CFG).verify(keyframe(0, fa, pa, CFG), keyframe(1, fb, pb, CFG), odom, travelled_m=100.0)
    assert not res.accepted
    assert res.reason.startswith("implausible") and res.gate == "implausible"
    assert res.inlier_ratio > 0.7  # geometry alone would have passed


def test_too_few_points():
    fa, pa = scan(WORLD, POSE_A, 0)
    res = LoopVerifier(CFG).verify(keyframe(0, fa, pa, CFG), keyframe(1, fa, pa[:10], CFG))
    assert not res.accepted and res.reason == res.gate == "too few points"


@pytest.mark.parametrize("align_px, sharp", [(3.0, True), (0.0, False)])
def test_local_map_lays_earlier_frames_on_the_keyframe(align_px, sharp, monkeypatch):
    """Odometry poses 0.5 deg off smear land 1.5 km away by 13 m in a three-frame local map; laid on the
    keyframe by ICP, the earlier frames' coastlines fall on the true coastline (within the 1 m noise)."""
    from scipy.spatial import cKDTree

    from xpress_slam.backend.config import BackendConfig
    from xpress_slam.backend import loop_closure
    from xpress_slam.backend.loop_closure import LoopClosure

    assert loop_closure.LOCAL_MAP_FRAMES == 3
    monkeypatch.setattr(loop_closure, "LOCAL_MAP_ALIGN_PX", align_px)
    monkeypatch.setattr(loop_closure, "LOCAL_MAP_MAX_POINTS", 100000)
    cfg = BackendConfig(keyframes={"every_frames": 2})
    closure = LoopClosure(cfg)
    true = [POSE_A @ se2(7.0 * k, 0.0, np.deg2rad(0.3 * k)) for k in range(3)]
    est = [true[0] @ se2(0.0, 0.0, np.deg2rad(-0.5)), true[1] @ se2(0.0, 0.0, np.deg2rad(0.5)), true[2]]
    for k in range(3):
        frame, p = scan(WORLD, true[k], seed=10 + k)
        closure.process(k + 1, frame, est[k], p, 7.0 * k)
    local = closure.keyframes[3].points
    coast = transform_points(se2_inverse(true[2]), WORLD)
    d, _ = cKDTree(coast).query(local)
    far = np.hypot(local[:, 0], local[:, 1]) > 1000
    assert far.sum() > 100
    assert (np.percentile(d[far], 90) < 3.0) == sharp, np.percentile(d[far], 90)


def test_persistent_points_keep_the_land_and_drop_the_sea_spikes():
    """Three turns of one coastline (1 m noise, a fifth of it lost in each turn) with 500 sea spikes each,
    every turn its own: seen in >= 2 turns within 6 m keeps the coast; a spike survives only where a spike
    of another turn falls within 6 m by chance, 1 - exp(-2 x 500 / (pi (700^2 - 100^2)) x pi 6^2) = 7 %."""
    rng = np.random.default_rng(4)
    coast = WORLD[np.hypot(WORLD[:, 0], WORLD[:, 1]) < 1600.0]
    parts, is_land = [], []
    for _ in range(3):
        kept = coast[rng.random(len(coast)) > 0.2]
        land = kept + rng.normal(0, 1.0, kept.shape)
        r, a = np.sqrt(rng.uniform(100.0**2, 700.0**2, 500)), rng.uniform(0, 2 * np.pi, 500)
        spikes = r[:, None] * np.stack([np.cos(a), np.sin(a)], 1)
        parts.append(np.concatenate([land, spikes]))
        is_land.append(np.arange(len(land) + 500) < len(land))
    masks = persistent_points(parts, 6.0, 2)
    land_kept = np.mean(np.concatenate([m[k] for m, k in zip(masks, is_land)]))
    spikes_kept = np.mean(np.concatenate([m[~k] for m, k in zip(masks, is_land)]))
    assert land_kept > 0.98
    assert 0.03 < spikes_kept < 0.12
    assert all(m.all() for m in persistent_points(parts, 6.0, 1))
    assert persistent_points(parts[:1], 6.0, 2)[0].all()  # one frame: capped at 1 view, all kept
    all_three = np.mean(np.concatenate([m[~k] for m, k in zip(persistent_points(parts, 6.0, 3), is_land)]))
    assert all_three < 0.01


def test_persistence_radius_grows_with_range():
    """Two turns each holding a point 15 m from the other's, at 2 km and at 300 m: within 9.75 m they do not
    persist; with the arc of 0.35 deg added (12.2 m at 2 km, 1.8 m at 300 m) the far pair does, the near not."""
    a = np.array([[2000.0, 0.0], [0.0, 300.0]])
    b = np.array([[2000.0, 15.0], [15.0, 300.0]])
    assert not any(m.any() for m in persistent_points([a, b], 9.75, 2))
    far_near = persistent_points([a, b], 9.75, 2, np.deg2rad(0.35))
    assert [m.tolist() for m in far_near] == [[True, False], [True, False]]


def _clutter_keyframe(start: np.ndarray, seed: int, min_views: int) -> tuple[KeyframeData, np.ndarray]:
    """A keyframe's local map (LoopClosure) after three turns 7 m apart, each with 1200 sea spikes of its
    own, of a 2 m radar among 8 islands; and the keyframe's pose."""
    from xpress_slam.backend.config import BackendConfig
    from xpress_slam.backend.loop_closure import LoopClosure

    settings = RadarSettings(resolution_m=2.0, max_range_m=1650.0, min_range_m=40.0, image_size_px=1650)
    closure = LoopClosure(BackendConfig(keyframes={"every_frames": 2},
                                        verification={"local_map_min_views": min_views}))
    poses = [start @ se2(7.0 * k, 0.0, np.deg2rad(0.3 * k)) for k in range(3)]
    for k, pose in enumerate(poses):
        frame, p = scan(ISLANDS_8, pose, seed=10 * seed + k, settings=settings, n_clutter=1200)
        closure.process(k + 1, frame, pose, p, 7.0 * k)
    return closure.keyframes[3], poses[-1]


ISLANDS_8 = archipelago(1, n_islands=8)


@pytest.mark.parametrize("min_views, accepted", [(1, False), (2, True)])
def test_a_loop_in_a_rough_sea_passes_the_overlap_gate_on_persistent_points(min_views, accepted):
    """Two passes 34 m apart, each keyframe's three turns with more sea spikes than land points: on all
    points the spikes, which match nothing, hold the overlap under the gate; on the points that persist
    from turn to turn it is the land's, and the loop is found with its true pose."""
    ka, pose_a = _clutter_keyframe(POSE_A, 1, min_views)
    kb, pose_b = _clutter_keyframe(POSE_A @ se2(26.0, -30.0, np.deg2rad(25.0)), 2, min_views)
    true_rel = se2_inverse(pose_a) @ pose_b
    res = LoopVerifier(CFG).verify(ka, kb, true_rel @ se2(20.0, -10.0, np.deg2rad(2.0)), travelled_m=2000.0)
    assert res.accepted == accepted, res.reason
    if accepted:
        err = se2_params(relative_pose(true_rel, res.relative))
        assert np.hypot(err[0], err[1]) < 2.0 and abs(np.rad2deg(err[2])) < 0.3
        assert res.inlier_ratio > 0.6
    else:
        assert res.gate in ("coarse overlap", "overlap") and res.inlier_ratio < CFG.min_inlier_ratio
