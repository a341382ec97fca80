"""The one frame reading: unreadable frames come back as None (logged once), frames in order, the
prefetching thread gone however the loop ends; the odometry's frame loop resumes to the same result."""

from __future__ import annotations

import logging
import threading

import numpy as np
import pytest

from tests.test_gaps import FrameSubset
from xpress_slam.errors import FrameReadError
from xpress_slam.frames import FrameReader, read_frame, readable_frames


class _Numbers:
    """A sequence of 6 'frames' (their indices); frame 2 is unreadable, frame 4 has a reader bug."""

    def __len__(self):
        return 6

    def __getitem__(self, i):
        if i == 2:
            raise FrameReadError("radar image not found", f"frame {i}")
        if i == 4:
            raise RuntimeError("reader bug")
        return i


def test_an_unreadable_frame_is_none_and_logged_once(caplog):
    with caplog.at_level(logging.WARNING, logger="xpress_slam.frames"):
        assert read_frame(_Numbers(), 1) == 1 and read_frame(_Numbers(), 2) is None
    assert [r.getMessage() for r in caplog.records] == ["frame 2: radar image not found; skipped"]
    skipped: list[int] = []
    assert list(readable_frames(_Numbers(), [0, 1, 2, 3], skipped)) == [(0, 0), (1, 1), (3, 3)]
    assert skipped == [2]
    with pytest.raises(RuntimeError, match="reader bug"):  # not a read error: a bug, it propagates
        read_frame(_Numbers(), 4)


@pytest.mark.parametrize("prefetch", [False, True])
def test_frame_reader_gives_the_frames_in_order_with_or_without_prefetch(prefetch):
    before = set(threading.enumerate())
    with FrameReader(_Numbers(), start=1, prefetch=prefetch) as reader:
        assert [reader.read(i) for i in (1, 2, 3)] == [1, None, 3]
        with pytest.raises(ValueError, match="in order"):
            reader.read(5)
        with pytest.raises(RuntimeError, match="reader bug"):
            reader.read(4)
    assert [t for t in threading.enumerate() if t not in before and t.is_alive()] == []


def test_odometry_pipeline_stopped_and_resumed_equals_the_uninterrupted_run(small_sequence):
    from xpress_slam.config import XpressSlamConfig
    from xpress_slam.odometry import OdometryPipeline

    seq = FrameSubset(small_sequence, range(24), missing=[15])
    cfg = XpressSlamConfig()
    full = OdometryPipeline(cfg).run(seq)
    part = OdometryPipeline(cfg).run(seq, stop=lambda i: i == 9)
    assert part.interrupted and part.n_frames == 10 and part.checkpoint is not None
    resumed = OdometryPipeline(cfg).run(seq, resume=part.checkpoint)
    assert not resumed.interrupted and resumed.n_frames == 24 and resumed.n_skipped == full.n_skipped == 1
    np.testing.assert_array_equal(resumed.trajectory.stamps_ns, full.trajectory.stamps_ns)
    np.testing.assert_allclose(resumed.trajectory.xy, full.trajectory.xy, atol=1e-9)
    np.testing.assert_allclose(resumed.trajectory.yaw, full.trajectory.yaw, atol=1e-12)
    assert resumed.skipped.tolist() == full.skipped.tolist() and resumed.skipped[15]
