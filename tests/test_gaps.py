"""Gaps in time are data: missing frames are bridged by the motion model, stamps matched to a tolerance."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from tests.layouts import write_moana
from xpress_slam.config import XpressSlamConfig
from xpress_slam.datasets import open_sequence
from xpress_slam.datasets.base import match_stamps
from xpress_slam.errors import FrameReadError
from xpress_slam.evaluation.trajectory import default_origin, evaluate_trajectory
from xpress_slam.odometry import run_odometry


class FrameSubset:
    """Some frames of a sequence (``keep``), of which ``missing`` raise FrameReadError as unreadable."""

    def __init__(self, base, keep, missing=()):
        self.base, self.keep, self.missing = base, list(keep), set(missing)
        self.name, self.settings, self.gps = base.name, base.settings, base.gps
        self.ground_truth, self.geodetic_origin, self.metadata = base.ground_truth, base.geodetic_origin, {}
        self.stamps_ns = np.asarray(base.stamps_ns)[self.keep]

    def __len__(self):
        return len(self.keep)

    def __getitem__(self, k):
        if self.keep[k] in self.missing:
            raise FrameReadError("radar image not found", f"frame {self.keep[k]}")
        return self.base[self.keep[k]]


def _ate(sequence, traj) -> float:
    origin = default_origin(sequence.gps, sequence.geodetic_origin)
    return evaluate_trajectory(traj, sequence.gps, origin, XpressSlamConfig().evaluation).ate_rmse_m


@pytest.mark.parametrize("every, factor", [(5, 1.5), (2, 3.0)])
def test_missing_frames_cost_no_more_than_the_gap(small_sequence, every, factor):
    """Every k-th frame listed but unreadable: the ATE (all slots, the missing ones predicted) stays
    within ``factor`` of the same images with the gaps closed (before: 42 m against 4.9 m, 388 m against 3.3 m)."""
    n = len(small_sequence)
    missing = [i for i in range(n) if i % every == every - 1]
    present = [i for i in range(n) if i not in missing]
    cfg = XpressSlamConfig()
    gapped = run_odometry(FrameSubset(small_sequence, range(n), missing), cfg)
    closed = run_odometry(FrameSubset(small_sequence, present), cfg)
    assert gapped.n_skipped == len(missing) and len(gapped.trajectory) == n
    ate_gapped, ate_closed = _ate(small_sequence, gapped.trajectory), _ate(small_sequence, closed.trajectory)
    assert ate_gapped <= factor * ate_closed, (ate_gapped, ate_closed)
    # the registered frames themselves see the same data either way: the same poses
    np.testing.assert_allclose(gapped.trajectory.x[present], closed.trajectory.x, atol=1e-6)


def test_missing_frame_keeps_the_motion_model():
    """A missing frame is predicted from the last velocity and does not reset it."""
    from xpress_slam.odometry import RadarOdometry

    odo = RadarOdometry()
    odo.last_stamp_ns, odo.velocity, odo.velocity_known = 0, np.array([5.0, 0.0, 0.01]), True
    pose = odo.register_missing(2_000_000_000).pose
    assert pose[0, 2] == pytest.approx(10.0, rel=1e-3)
    assert odo.velocity_known and odo.last_stamp_ns == 0 and np.allclose(odo.velocity, [5.0, 0.0, 0.01])
    pose = odo.register_missing(4_000_000_000).pose  # the second missing frame: twice the step, from the last good one
    assert pose[0, 2] == pytest.approx(20.0, rel=1e-3)


def test_match_stamps_within_tolerance_one_to_one():
    listed = np.array([1000, 2000, 3000, 4000])
    named = np.array([1001, 1999, 3500, 4002])
    np.testing.assert_array_equal(match_stamps(listed, named, 5), [0, 1, -1, 3])
    np.testing.assert_array_equal(match_stamps(np.array([1000, 1002]), np.array([1001]), 5), [0, -1])


def test_data_stamp_a_millisecond_off_the_file_names_is_the_same_frames(tmp_path, caplog):
    """Before: every frame twice, once without an image (10 slots, 5 unreadable)."""
    lay = write_moana(tmp_path / "s")
    f = lay.path / "data_stamp.csv"
    rows = [r.split(",") for r in f.read_text().splitlines()]
    f.write_text("".join(f"{int(s) + 1_000_000 if k == 'X_band_radar' else s},{k}\n" for s, k in rows))
    with caplog.at_level(logging.WARNING):
        seq = open_sequence(lay.path)
    assert len(seq) == 5 and seq.metadata["listed_without_image"] == 0
    np.testing.assert_array_equal(seq.stamps_ns, np.asarray(lay.stamps_ns) + 1_000_000)
    assert caplog.text.count("differ from their image file names") == 1 and "5 listed" in caplog.text
    for i in range(5):
        seq[i]
