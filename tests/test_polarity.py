"""One polarity setting, ``dataset.inverted``, applied where frames enter: every stage then sees the
same frame whether the data was recorded bright-on-dark or dark-on-bright."""

from __future__ import annotations

import shutil

import cv2
import numpy as np

from layouts import write_rosbag
from xpress_slam.backend.verification import POLAR_N_AZIMUTH, POLAR_N_RANGE
from xpress_slam.datasets import open_sequence
from xpress_slam.datasets.config import DatasetConfig
from xpress_slam.place_recognition import make_place_recognizer
from xpress_slam.radar.config import PointsConfig
from xpress_slam.radar.points import extract_points
from xpress_slam.radar.polar import frame_polar

FRAMES = (0, 40)


def _inverted_copy(src, dst, frames):
    """The MOANA folder ``src`` copied to ``dst`` with the PNGs of ``frames`` stored dark-on-bright."""
    shutil.copytree(src, dst)
    paths = sorted((dst / "sensor_data" / "X_band_radar").glob("*.png"))
    for i in frames:
        cv2.imwrite(str(paths[i]), 255 - cv2.imread(str(paths[i]), cv2.IMREAD_UNCHANGED))
    return dst


def test_inverted_frames_read_with_dataset_inverted_give_the_same_points_polar_and_descriptors(
        small_sequence, small_sequence_dir, tmp_path):
    inverted = open_sequence(_inverted_copy(small_sequence_dir, tmp_path / "inv", FRAMES),
                             DatasetConfig(inverted=True))
    assert inverted.settings.inverted and not small_sequence.settings.inverted
    points = PointsConfig()
    recognizers = [make_place_recognizer(name) for name in ("xpress", "scancontext", "referee")]
    for i in FRAMES:
        plain, read = small_sequence[i], inverted[i]
        assert read.image.mean() < 128  # echoes bright again: mostly dark water
        np.testing.assert_array_equal(read.image, plain.image)
        pts = extract_points(plain, points)
        assert len(pts) > 100
        np.testing.assert_array_equal(extract_points(read, points), pts)
        np.testing.assert_array_equal(frame_polar(read, POLAR_N_AZIMUTH, POLAR_N_RANGE)[0],
                                      frame_polar(plain, POLAR_N_AZIMUTH, POLAR_N_RANGE)[0])
        for pr in recognizers:
            a, b = pr.describe(plain), pr.describe(read)
            for name, value in vars(a).items():
                np.testing.assert_array_equal(vars(b)[name], value, err_msg=f"{pr.name}: {name}")


def test_the_inverted_frames_read_plainly_are_the_negative(small_sequence, small_sequence_dir, tmp_path):
    raw = open_sequence(_inverted_copy(small_sequence_dir, tmp_path / "inv", FRAMES[:1]))
    np.testing.assert_array_equal(raw[0].image, 255 - small_sequence[0].image)
    assert not np.array_equal(extract_points(raw[0], PointsConfig()), extract_points(small_sequence[0], PointsConfig()))


def test_a_bag_read_with_dataset_inverted_gives_the_negative(tmp_path):
    lay = write_rosbag(tmp_path / "run.bag")
    seq = open_sequence(lay.path, DatasetConfig(inverted=True))
    assert seq.settings.inverted
    np.testing.assert_array_equal(seq[1].image, 255 - lay.images[1])
