"""MOANA reader on the exact layout: bit depths, frame order, gt_pose.csv, settings, bad input."""

import logging

import cv2
import numpy as np
import pytest

from layouts import find_targets, frame_index_of, target_positions, write_moana
from xpress_slam.datasets import open_sequence
from xpress_slam.datasets.config import DatasetConfig
from xpress_slam.datasets.moana import MoanaSequence
from xpress_slam.errors import DataError, FrameReadError


@pytest.mark.parametrize("bits", [8, 16])
def test_bit_depths_and_starboard_target_stays_starboard(tmp_path, bits):
    lay = write_moana(tmp_path / "island01", bits=bits)
    seq = open_sequence(lay.path)
    assert len(seq) == 5
    np.testing.assert_array_equal(seq.stamps_ns, lay.stamps_ns)
    frame = seq[2]
    assert frame.image.dtype == np.uint8
    np.testing.assert_array_equal(frame.image, lay.images[2])
    found, want = find_targets(frame.image), target_positions(frame.image.shape[0])
    assert found == want
    assert found["starboard"][1] > frame.image.shape[1] / 2  # right half = starboard


def test_order_from_data_stamp_or_file_names(tmp_path):
    with_stamp = open_sequence(write_moana(tmp_path / "a", data_stamp=True).path)
    without = open_sequence(write_moana(tmp_path / "b", data_stamp=False).path)
    assert with_stamp.metadata["frame_order"] == "data_stamp.csv"
    assert without.metadata["frame_order"] == "file names"
    np.testing.assert_array_equal(with_stamp.stamps_ns, without.stamps_ns)
    assert [frame_index_of(without[i].image) for i in range(5)] == list(range(5))


def test_gt_pose_with_header_and_covariance(tmp_path):
    lay = write_moana(tmp_path / "s", gt_header=True)
    seq = open_sequence(lay.path)
    np.testing.assert_array_equal(seq.gps.stamps_ns, lay.gps_stamps_ns)
    np.testing.assert_allclose(seq.gps.lat_deg, lay.lat_deg, atol=1e-9)
    np.testing.assert_allclose(seq.gps.lon_deg, lay.lon_deg, atol=1e-9)
    assert seq.gps.covariance.shape == (len(lay.gps_stamps_ns), 3, 3)
    assert seq.gps.covariance[0, 2, 2] == pytest.approx(0.04)
    seq4 = open_sequence(write_moana(tmp_path / "t", covariance=False).path)
    assert seq4.gps.covariance is None


def test_island_port_settings_by_name_and_config(tmp_path):
    island = open_sequence(write_moana(tmp_path / "island_01").path)
    port = open_sequence(write_moana(tmp_path / "Port_02").path)
    assert island.settings.max_range_m == 3328.0 and port.settings.max_range_m == 2498.0
    # 256 px images keep the range: resolution = range / half the width
    assert port.settings.resolution_m == pytest.approx(2498.0 / 128)
    forced = open_sequence(tmp_path / "Port_02", DatasetConfig(moana_type="island"))
    assert forced.settings.max_range_m == 3328.0
    over = open_sequence(tmp_path / "Port_02", DatasetConfig(resolution_m=2.44, max_range_m=312.0))
    assert (over.settings.resolution_m, over.settings.max_range_m) == (2.44, 312.0)


def test_names_like_report_do_not_mean_port(tmp_path):
    seq = open_sequence(write_moana(tmp_path / "report" / "seq1").path)
    assert seq.metadata["sequence_type"] == "island"
    seq = open_sequence(write_moana(tmp_path / "MOANA_Port" / "seq1").path)
    assert seq.metadata["sequence_type"] == "port"


def test_corrupt_first_frame_does_not_stop_opening(tmp_path, caplog):
    lay = write_moana(tmp_path / "s")
    (lay.path / "sensor_data" / "X_band_radar" / f"{lay.stamps_ns[0]}.png").write_bytes(b"\x89PNG broken")
    with caplog.at_level(logging.WARNING):
        seq = open_sequence(lay.path)
    assert seq.settings.image_size_px == 256 and "looking for the image size" in caplog.text
    with pytest.raises(FrameReadError):
        seq[0]


def test_full_size_port_settings(tmp_path):
    root = tmp_path / "port03" / "sensor_data" / "X_band_radar"
    root.mkdir(parents=True)
    cv2.imwrite(str(root / "1000000000000000000.png"), np.zeros((2048, 2048), np.uint8))
    seq = open_sequence(tmp_path / "port03")
    assert (seq.settings.resolution_m, seq.settings.max_range_m, seq.settings.image_size_px) == (2.44, 2498.0, 2048)


def test_corrupt_png_in_the_middle_raises_for_that_index_only(tmp_path):
    lay = write_moana(tmp_path / "s")
    (lay.path / "sensor_data" / "X_band_radar" / f"{lay.stamps_ns[2]}.png").write_bytes(b"not a png at all")
    seq = open_sequence(lay.path)
    assert len(seq) == 5
    with pytest.raises(FrameReadError, match=f"{lay.stamps_ns[2]}.png"):
        seq[2]
    assert frame_index_of(seq[3].image) == 3 and seq[3].stamp_ns == lay.stamps_ns[3]


def test_listed_stamp_without_image_keeps_its_slot(tmp_path, caplog):
    lay = write_moana(tmp_path / "s")
    (lay.path / "sensor_data" / "X_band_radar" / f"{lay.stamps_ns[1]}.png").unlink()
    extra = int(lay.stamps_ns[-1]) + 2_500_000_000
    cv2.imwrite(str(lay.path / "sensor_data" / "X_band_radar" / f"{extra}.png"), lay.images[0])
    with caplog.at_level(logging.WARNING):
        seq = open_sequence(lay.path)
    text = caplog.text
    assert "data_stamp.csv:" in text and "have no image" in text and "not listed" in text
    assert len(seq) == 6 and seq.metadata["listed_without_image"] == 1
    with pytest.raises(FrameReadError, match="not found"):
        seq[1]
    assert frame_index_of(seq[2].image) == 2 and seq.stamps_ns[2] == lay.stamps_ns[2]


def test_unsorted_and_duplicate_data_stamp_rows_warn_with_line(tmp_path, caplog):
    lay = write_moana(tmp_path / "s")
    f = lay.path / "data_stamp.csv"
    rows = [r for r in f.read_text().splitlines() if r.endswith("X_band_radar")]
    f.write_text("\n".join([rows[1], rows[0], *rows[1:]]) + "\n")
    with caplog.at_level(logging.WARNING):
        seq = open_sequence(lay.path)
    assert "data_stamp.csv:2" in caplog.text and "not strictly increasing" in caplog.text
    np.testing.assert_array_equal(seq.stamps_ns, lay.stamps_ns)


def test_bad_gt_pose_names_file_and_line(tmp_path):
    lay = write_moana(tmp_path / "s")
    gt = lay.path / "gt_pose.csv"
    lines = gt.read_text().splitlines()
    lines[3] = lines[3] + ",9"
    gt.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"gt_pose.csv:4: expected 4 or 13 fields, found 14"):
        MoanaSequence(lay.path)
    lines[3] = "1625124349160000000,129.3,36.0,1.0"  # lat/lon swapped beyond range? lat 129 is impossible
    gt.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"gt_pose.csv:4: lat/lon out of range"):
        MoanaSequence(lay.path)


def test_radar_meta_numbers_are_checked_and_the_pulse_is_read(tmp_path):
    lay = write_moana(tmp_path / "s")
    meta = lay.path / "radar_meta.yaml"
    meta.write_text("radar:\n  resolution_m: 1.5\n  pulse_length_m: 22\n")
    assert MoanaSequence(lay.path).settings.pulse_length_m == 22.0
    meta.write_text("radar:\n  resolution_m: fast\n")
    with pytest.raises(DataError, match=r"radar_meta.yaml: resolution_m must be a number, got 'fast'"):
        MoanaSequence(lay.path)
    meta.write_text("radar:\n  pulse_length_m: -3\n")
    with pytest.raises(DataError, match=r"radar_meta.yaml: pulse_length_m must be positive"):
        MoanaSequence(lay.path)


def test_missing_gps_warns_and_gps_is_none(tmp_path, caplog):
    lay = write_moana(tmp_path / "s")
    (lay.path / "gt_pose.csv").unlink()
    with caplog.at_level(logging.WARNING):
        seq = open_sequence(lay.path)
    assert seq.gps is None and "no gt_pose.csv" in caplog.text


def test_gps_in_another_time_base_warns(tmp_path, caplog):
    lay = write_moana(tmp_path / "s")
    gt = lay.path / "gt_pose.csv"
    rows = [r.split(",") for r in gt.read_text().splitlines()]
    gt.write_text("".join(",".join([str(int(r[0]) // 10**9)] + r[1:]) + "\n" for r in rows))  # seconds
    with caplog.at_level(logging.WARNING):
        open_sequence(lay.path)
    assert "look like seconds" in caplog.text and "do not overlap" in caplog.text


def test_rotation_and_flip_options_restore_heading_up(tmp_path):
    lay = write_moana(tmp_path / "s", data_stamp=False)
    for s, img in zip(lay.stamps_ns, lay.images):  # rewrite as a mirrored, 90 deg counter-clockwise image
        cv2.imwrite(str(lay.path / "sensor_data" / "X_band_radar" / f"{s}.png"), np.rot90(img[:, ::-1], 1))
    raw = open_sequence(lay.path)[0].image
    assert find_targets(raw) != target_positions(raw.shape[0])
    # undo: rotate 90 clockwise, then mirror
    fixed = open_sequence(lay.path, DatasetConfig(rotate_deg=90, flip_lr=True))[0].image
    np.testing.assert_array_equal(fixed, lay.images[0])


def test_frame_of_another_size_raises_for_its_index_only(tmp_path):
    lay = write_moana(tmp_path / "s")
    cv2.imwrite(str(lay.path / "sensor_data" / "X_band_radar" / f"{lay.stamps_ns[3]}.png"), lay.images[3][:128, :128])
    seq = open_sequence(lay.path)
    with pytest.raises(FrameReadError, match="image is 128 px, the sequence's others are 256 px"):
        seq[3]
    assert frame_index_of(seq[4].image) == 4


def test_antenna_turn_defaults_and_radar_meta(tmp_path):
    lay = write_moana(tmp_path / "s")
    s = MoanaSequence(lay.path).settings
    assert (s.rotation_rpm, s.rotation_direction, s.stamp_moment, s.intra_scan_motion) == \
        (24.0, "clockwise", "middle", True)
    meta = lay.path / "radar_meta.yaml"
    meta.write_text("radar:\n  rotation_rpm: 30\n  stamp_moment: start\n  intra_scan_motion: false\n")
    s = MoanaSequence(lay.path).settings
    assert (s.rotation_period_s, s.stamp_moment, s.intra_scan_motion) == (2.0, "start", False)
    assert MoanaSequence(lay.path, DatasetConfig(stamp_moment="end")).settings.stamp_moment == "end"
    meta.write_text("radar:\n  rotation_direction: widdershins\n")
    with pytest.raises(DataError, match=r"radar_meta.yaml: rotation_direction must be one of clockwise"):
        MoanaSequence(lay.path)


def test_sequence_of_an_earlier_simulator_is_read_as_one_pose_per_turn(tmp_path):
    """radar_meta.yaml of a simulator that did not write intra_scan_motion (it rendered every turn from
    one pose) must not be deskewed; the same file without the simulator's section is real data."""
    lay = write_moana(tmp_path / "s")
    meta = lay.path / "radar_meta.yaml"
    meta.write_text("radar:\n  resolution_m: 3.25\nsimulator:\n  scenario: small_loop\n")
    assert MoanaSequence(lay.path).settings.intra_scan_motion is False
    meta.write_text("radar:\n  resolution_m: 3.25\n")
    assert MoanaSequence(lay.path).settings.intra_scan_motion is True


def test_simulated_sequence_carries_its_antenna_turn(small_sequence, distorted_sequence_dir):
    from xpress_slam.datasets import open_sequence
    from xpress_slam.simulation.config import SensorConfig

    assert SensorConfig().intra_scan_motion  # the default render: each spoke from its own pose
    for seq, distorted in ((small_sequence, False), (open_sequence(distorted_sequence_dir), True)):
        s = seq.settings
        assert (s.rotation_rpm, s.rotation_direction, s.stamp_moment, s.intra_scan_motion) == \
            (24.0, "clockwise", "middle", distorted)
