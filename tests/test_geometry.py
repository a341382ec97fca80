"""SE(2) helpers, the data model's pixel convention and the polar conversion, against known answers."""

import numpy as np
import pytest

from xpress_slam.geometry import (compass_to_yaw, points_to_3d, pose_distance, quaternion_to_yaw, relative_pose, se2,
                                  se2_inverse, se2_params, se2_to_se3, se3_to_se2, transform_points, wrap_angle,
                                  yaw_to_compass, yaw_to_quaternion)
from xpress_slam.radar.polar import cartesian_to_polar, polar_to_cartesian, range_mask
from xpress_slam.radar.rotation import estimate_rotation
from xpress_slam.types import RadarSettings, Trajectory, pixel_to_vessel, vessel_to_pixel


def test_se2_compose_and_inverse():
    a = se2(10.0, -3.0, 0.3)
    b = se2(2.0, 1.0, -1.1)
    np.testing.assert_allclose(se2_inverse(a) @ a, np.eye(3), atol=1e-12)
    rel = relative_pose(a, a @ b)
    np.testing.assert_allclose(rel, b, atol=1e-12)
    np.testing.assert_allclose(se2_params(a @ b)[2], wrap_angle(0.3 - 1.1))


def test_point_ahead_of_a_ship_heading_north():
    # ship at (100, 200) heading north (yaw = +90 deg): a point 50 m ahead is 50 m north of it
    pose = se2(100.0, 200.0, np.pi / 2)
    np.testing.assert_allclose(transform_points(pose, [[50.0, 0.0]]), [[100.0, 250.0]], atol=1e-9)
    # and a point 10 m to port (y > 0) is to the west
    np.testing.assert_allclose(transform_points(pose, [[0.0, 10.0]]), [[90.0, 200.0]], atol=1e-9)


def test_se3_roundtrip_and_quaternions():
    yaw = np.array([-3.0, -0.5, 0.0, 1.2, 3.1])
    m = se2(np.arange(5.0), -np.arange(5.0), yaw)
    np.testing.assert_allclose(se3_to_se2(se2_to_se3(m)), m, atol=1e-12)
    np.testing.assert_allclose(quaternion_to_yaw(yaw_to_quaternion(yaw)), yaw, atol=1e-12)


def test_compass_conversion():
    assert compass_to_yaw(0.0) == pytest.approx(np.pi / 2)  # north
    assert compass_to_yaw(np.pi / 2) == pytest.approx(0.0)  # east
    assert yaw_to_compass(np.pi) == pytest.approx(3 * np.pi / 2)  # west


def test_pixel_convention_bow_up_starboard_right():
    s = RadarSettings(resolution_m=2.0, image_size_px=101)
    # 100 m ahead -> 50 px above the centre row 50; 20 m to starboard (y = -20) -> 10 px right
    rows, cols = vessel_to_pixel(np.array([[100.0, -20.0]]), s)
    assert rows[0] == pytest.approx(0.0) and cols[0] == pytest.approx(60.0)
    np.testing.assert_allclose(pixel_to_vessel(rows, cols, s), [[100.0, -20.0]])


def test_polar_rows_are_bearings_clockwise_from_bow():
    size, res = 201, 5.0
    img = np.zeros((size, size), np.uint8)
    c = (size - 1) // 2
    img[c - 40, c] = 255  # 200 m dead ahead
    img[c, c + 60] = 255  # 300 m to starboard (bearing 90 deg)
    polar = cartesian_to_polar(img, res, n_azimuth=360, n_range=100, max_range_m=500.0)
    ahead = np.unravel_index(np.argmax(polar[:10]), polar[:10].shape)
    assert ahead[0] in (0, 1, 359) and abs((ahead[1] + 0.5) * 5.0 - 200.0) <= 5.0
    starboard = polar[80:100]
    az, rng = np.unravel_index(np.argmax(starboard), starboard.shape)
    assert abs(80 + az - 90) <= 1 and abs((rng + 0.5) * 5.0 - 300.0) <= 5.0


def test_polar_cartesian_roundtrip_keeps_a_blob():
    size, res = 257, 4.0
    img = np.zeros((size, size), np.uint8)
    img[40:60, 150:170] = 200
    polar = cartesian_to_polar(img, res, n_azimuth=1440)
    back = polar_to_cartesian(polar, res, size, max_range_m=size / 2 * res)
    assert back[50, 160] > 150 and back[200, 60] == 0


def test_range_mask():
    m = range_mask(101, 10.0, 75.0, 400.0)
    assert not m[50, 50] and m[50, 50 + 10] and not m[50, 100]


def test_rotation_estimate_sign():
    """A ship yawing to port by 5 deg sees its echoes move clockwise: yaw of b w.r.t. a = +5 deg."""
    rng = np.random.default_rng(1)
    polar_a = (rng.random((720, 200)) > 0.97).astype(np.float32) * 255
    polar_b = np.roll(polar_a, 10, axis=0)  # bearings + 5 deg
    est = estimate_rotation(polar_a, polar_b)
    assert np.degrees(est.yaw_rad) == pytest.approx(5.0, abs=0.05)
    assert est.peak_ratio > 3


def test_trajectory_interpolate_and_path_length():
    t = Trajectory(np.array([0, 10, 20]), np.array([0.0, 3.0, 3.0]), np.array([0.0, 4.0, 8.0]),
                   np.array([3.0, -3.0, -3.0]))
    np.testing.assert_allclose(t.path_length_m(), [0.0, 5.0, 9.0])
    mid = t.interpolate(np.array([5]))
    assert mid.x[0] == pytest.approx(1.5) and mid.y[0] == pytest.approx(2.0)
    # yaw interpolates across the +-pi seam, not through zero
    assert abs(abs(mid.yaw[0]) - np.pi) < 0.3


def test_fit_rigid_2d_recovers_a_known_motion_and_a_mirror():
    from xpress_slam.geometry import fit_rigid_2d

    rng = np.random.default_rng(3)
    src = rng.normal(size=(50, 2)) * 100.0
    m = se2(12.0, -7.0, 0.4)
    dst = transform_points(m, src)
    r, t = fit_rigid_2d(src, dst)
    np.testing.assert_allclose(r, m[:2, :2], atol=1e-9)
    np.testing.assert_allclose(t, m[:2, 2], atol=1e-9)
    mirrored = dst * np.array([1.0, -1.0])
    r_proper, _ = fit_rigid_2d(src, mirrored)
    r_mirror, _ = fit_rigid_2d(src, mirrored, allow_reflection=True)
    assert np.linalg.det(r_proper) == pytest.approx(1.0) and np.linalg.det(r_mirror) == pytest.approx(-1.0)


def test_pose_distance_is_translation_plus_yaw_times_the_lever():
    a = se2(10.0, -5.0, 0.3)
    b = a @ se2(3.0, 4.0, np.deg2rad(2.0))
    assert pose_distance(a, b, 500.0) == pytest.approx(5.0 + np.deg2rad(2.0) * 500.0)
    assert pose_distance(b, a, 1000.0) == pytest.approx(5.0 + np.deg2rad(2.0) * 1000.0)
    # the yaw is wrapped: a turn of 359 degrees is 1 degree away
    assert pose_distance(a, a @ se2(0.0, 0.0, np.deg2rad(359.0)), 100.0) == pytest.approx(np.deg2rad(1.0) * 100.0)


def test_points_to_3d_adds_a_zero_z():
    p = points_to_3d(np.array([[1.0, 2.0], [3.0, -4.0]]))
    np.testing.assert_array_equal(p, [[1.0, 2.0, 0.0], [3.0, -4.0, 0.0]])
    assert points_to_3d(np.zeros((0, 2))).shape == (0, 3)


def test_frame_index_counts_negative_indices_from_the_end():
    from xpress_slam.types import frame_index

    assert [frame_index(i, 5) for i in (0, 4, -1, -5)] == [0, 4, 4, 0]
    for bad in (5, -6):
        with pytest.raises(IndexError):
            frame_index(bad, 5)
