"""Pohang Canal reader on the exact layout: polarity, orientation, stamps, GPS columns, baseline."""

import logging

import numpy as np
import pytest

from layouts import ORIGIN, find_targets, frame_index_of, target_positions, write_pohang
from xpress_slam.datasets import guess_format, open_sequence
from xpress_slam.datasets.config import DatasetConfig
from xpress_slam.datasets import pohang
from xpress_slam.datasets.pohang import PohangGpsColumns, PohangLayout, PohangSequence
from xpress_slam.errors import DataError, FrameReadError
from xpress_slam.geometry import wrap_angle


def test_inverted_on_load_and_starboard_stays_starboard(tmp_path):
    lay = write_pohang(tmp_path / "pohang00")
    assert guess_format(lay.path) == "pohang"
    seq = open_sequence(lay.path)
    assert seq.settings.inverted and seq.settings.resolution_m == 0.81
    assert seq.settings.max_range_m == pytest.approx(0.81 * 128)
    np.testing.assert_array_equal(seq.stamps_ns, lay.stamps_ns)
    frame = seq[1]
    np.testing.assert_array_equal(frame.image, lay.images[1])  # bright echoes on dark sea
    assert find_targets(frame.image) == target_positions(frame.image.shape[0])
    raw = open_sequence(lay.path, DatasetConfig(inverted=False))[1].image
    np.testing.assert_array_equal(raw, 255 - lay.images[1])


def test_resolution_from_the_pohang_layout_and_global_override(tmp_path, monkeypatch):
    lay = write_pohang(tmp_path / "p", baseline=False)
    assert open_sequence(lay.path).settings.resolution_m == 0.81
    monkeypatch.setattr(pohang, "LAYOUT", PohangLayout(resolution_m=0.5))
    assert open_sequence(lay.path).settings.resolution_m == 0.5
    assert open_sequence(lay.path, DatasetConfig(resolution_m=1.2)).settings.resolution_m == 1.2


def test_timestamp_column_order_is_detected(tmp_path):
    a = open_sequence(write_pohang(tmp_path / "a", seq_first=False).path)
    b = open_sequence(write_pohang(tmp_path / "b", seq_first=True).path)
    np.testing.assert_array_equal(a.stamps_ns, b.stamps_ns)
    assert [frame_index_of(b[i].image) for i in range(len(b))] == list(range(5))


def test_gps_columns_and_hemispheres(tmp_path, monkeypatch):
    lay = write_pohang(tmp_path / "p", baseline=False)
    seq = open_sequence(lay.path)
    np.testing.assert_array_equal(seq.gps.stamps_ns, lay.gps_stamps_ns)
    np.testing.assert_allclose(seq.gps.lat_deg, lay.lat_deg, atol=1e-9)
    np.testing.assert_allclose(seq.gps.lon_deg, lay.lon_deg, atol=1e-9)
    assert seq.geodetic_origin == pytest.approx(ORIGIN)
    # the same file with lat/lon in other columns, described by the layout
    gps = lay.path / "navigation" / "gps.txt"
    rows = [r.split("\t") for r in gps.read_text().splitlines()]
    gps.write_text("".join("\t".join([r[0], r[1], r[4], r[5], r[2], r[3], *r[6:]]) + "\n" for r in rows))
    with pytest.raises(DataError, match="gps.txt:1: lat/lon out of range"):
        open_sequence(lay.path)  # default columns now read longitude as latitude
    columns = PohangGpsColumns(lat=4, lat_hemisphere=5, lon=2, lon_hemisphere=3)
    monkeypatch.setattr(pohang, "LAYOUT", PohangLayout(gps_columns=columns))
    moved = open_sequence(lay.path)
    np.testing.assert_allclose(moved.gps.lat_deg, lay.lat_deg, atol=1e-9)


def test_nmea_degrees_minutes_are_converted(tmp_path, caplog):
    lay = write_pohang(tmp_path / "p", baseline=False)
    gps = lay.path / "navigation" / "gps.txt"
    rows = [r.split("\t") for r in gps.read_text().splitlines()]

    def nmea(deg):
        d = np.floor(deg)
        return f"{d * 100 + (deg - d) * 60:.7f}"

    gps.write_text("".join("\t".join([r[0], r[1], nmea(float(r[2])), r[3], nmea(float(r[4])), *r[5:]]) + "\n"
                           for r in rows))
    with caplog.at_level(logging.WARNING):
        seq = open_sequence(lay.path)
    assert "NMEA" in caplog.text
    np.testing.assert_allclose(seq.gps.lat_deg, lay.lat_deg, atol=1e-8)


def test_low_quality_fixes_are_dropped(tmp_path, caplog):
    lay = write_pohang(tmp_path / "p", baseline=False)
    gps = lay.path / "navigation" / "gps.txt"
    rows = [r.split("\t") for r in gps.read_text().splitlines()]
    rows[3][7] = "0"
    gps.write_text("".join("\t".join(r) + "\n" for r in rows))
    with caplog.at_level(logging.WARNING):
        seq = open_sequence(lay.path)
    assert len(seq.gps) == len(rows) - 1 and "fix quality below 1" in caplog.text


def test_bad_gps_row_names_the_line(tmp_path):
    lay = write_pohang(tmp_path / "p", baseline=False)
    gps = lay.path / "navigation" / "gps.txt"
    lines = gps.read_text().splitlines()
    lines[2] = "\t".join(lines[2].split("\t")[:9])
    gps.write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"gps.txt:3: expected 11 fields, found 9"):
        PohangSequence(lay.path)


def test_baseline_is_placed_in_enu_by_a_fit_to_gps(tmp_path):
    lay = write_pohang(tmp_path / "p", baseline=True, baseline_rotation_deg=30.0)
    seq = open_sequence(lay.path)
    assert seq.metadata["baseline_fit"]["placed"]
    gt = seq.ground_truth
    assert gt is not None and gt.frame == "enu"
    np.testing.assert_allclose(gt.xy, lay.truth_xy, atol=0.01)
    np.testing.assert_allclose(wrap_angle(gt.yaw - lay.extra["yaw_enu"]), 0.0, atol=1e-6)
    assert seq.metadata["baseline_fit"]["yaw_vs_course_deg"] < 5.0


def test_mirrored_baseline_frame_is_recognised(tmp_path):
    lay = write_pohang(tmp_path / "p", baseline=True, baseline_rotation_deg=0.0)
    b = lay.path / "navigation" / "baseline.txt"
    rows = [r.split("\t") for r in b.read_text().splitlines()]
    for r in rows:  # x north, y east (a north-east-down style file): swap x and y
        r[1], r[2] = r[2], r[1]
    b.write_text("".join("\t".join(r) + "\n" for r in rows))
    seq = open_sequence(lay.path)
    assert seq.metadata["baseline_fit"]["mirrored"]
    np.testing.assert_allclose(seq.ground_truth.xy, lay.truth_xy, atol=0.01)


def test_baseline_that_does_not_fit_gps_stays_metadata(tmp_path, caplog):
    lay = write_pohang(tmp_path / "p", baseline=True)
    b = lay.path / "navigation" / "baseline.txt"
    rows = [r.split("\t") for r in b.read_text().splitlines()]
    rng = np.random.default_rng(0)
    for r in rows:
        r[1], r[2] = f"{rng.uniform(-500, 500):.3f}", f"{rng.uniform(-500, 500):.3f}"
    b.write_text("".join("\t".join(r) + "\n" for r in rows))
    with caplog.at_level(logging.WARNING):
        seq = open_sequence(lay.path)
    assert seq.ground_truth is None and len(seq.metadata["baseline"]) == len(rows)
    assert "baseline.txt: kept as metadata only" in caplog.text


def test_missing_image_and_missing_timestamps(tmp_path, caplog):
    lay = write_pohang(tmp_path / "p", baseline=False)
    (lay.path / "radar" / "images" / "000016.png").unlink()
    with caplog.at_level(logging.WARNING):
        seq = open_sequence(lay.path)
    assert "timestamp.txt:3" in caplog.text and len(seq) == 5
    with pytest.raises(FrameReadError, match="000016.png"):
        seq[2]
    assert frame_index_of(seq[3].image) == 3
    (lay.path / "radar" / "timestamp.txt").unlink()
    with pytest.raises(DataError, match="radar/timestamp.txt"):
        open_sequence(lay.path)


def test_yaml_config_reaches_the_pohang_reader(tmp_path, monkeypatch):
    from xpress_slam.config import load_config
    from xpress_slam.errors import ConfigError

    lay = write_pohang(tmp_path / "p", baseline=False)
    f = tmp_path / "c.yaml"
    f.write_text("dataset:\n  flip_lr: true\n  resolution_m: 0.7\n")
    monkeypatch.setattr(pohang, "LAYOUT", PohangLayout(gps_columns=PohangGpsColumns(min_quality=5)))
    seq = open_sequence(lay.path, load_config(f).dataset)
    assert seq.settings.resolution_m == 0.7 and seq.gps is None  # every fix has quality 4
    np.testing.assert_array_equal(seq[0].image, lay.images[0][:, ::-1])
    f.write_text("dataset:\n  pohang:\n    gps_columns:\n      min_quality: 5\n")
    with pytest.raises(ConfigError, match="the constant LAYOUT in xpress_slam.datasets.pohang") as err:
        load_config(f)
    assert err.value.line == 4


def test_antenna_turn_defaults_and_config(tmp_path):
    lay = write_pohang(tmp_path / "p")
    s = PohangSequence(lay.path).settings
    assert (s.rotation_rpm, s.rotation_direction, s.stamp_moment) == (24.0, "clockwise", "middle")
    s = PohangSequence(lay.path, DatasetConfig(rotation_rpm=40.0, stamp_moment="end")).settings
    assert (s.rotation_period_s, s.stamp_moment) == (1.5, "end")
