"""Every place-recognition method as the SLAM pipeline's loop-candidate source: on the short looped
simulated sequence each one proposes revisits that the verification accepts, and none of the accepted
loops is wrong (judged by its relative pose against the true one)."""

from __future__ import annotations

import pytest

from xpress_slam.config import load_config
from xpress_slam.pipeline import SlamPipeline
from xpress_slam.place_recognition import METHODS, make_place_recognizer, radvlad

# the small_loop sequence (80 frames) revisits its start ~55 frames later; keyframes every 4 frames
# give about six revisiting keyframes. No odometry candidate: every loop comes from the method.
# RadVLAD with a smaller vocabulary (the same algorithm, a cheaper k-means).
OVERRIDES = {"backend": {"keyframes": {"every_frames": 4}, "verification_workers": 0,
                         "candidates": {"recent_window_frames": 30, "odometry_radius_m": 0.0}}}


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
def test_slam_accepts_right_loops_with_every_method(small_sequence, method, monkeypatch):
    monkeypatch.setattr(radvlad, "RADVLAD", radvlad.RadVladSettings(n_clusters=8, n_range=64))
    cfg = load_config(None, {**OVERRIDES, "place_recognition": {"method": method}})
    res = SlamPipeline(cfg).run(small_sequence)
    assert res.candidates and all(c.source == "place recognition" for c in res.candidates)
    assert len(res.accepted) >= 3
    assert res.n_wrong_loops == 0 and all(c.wrong is False for c in res.accepted)
    assert res.metrics_optimized.ate_rmse_m < res.metrics_odometry.ate_rmse_m


@pytest.mark.parametrize("method", METHODS)
def test_the_default_threshold_of_every_method_lets_its_matches_through(method):
    pr = make_place_recognizer(method)
    cfg = load_config(None, {"place_recognition": {"method": method}})
    assert cfg.backend.candidates.min_score is None and pr.threshold(None) == pr.min_score
    lowest = {"xpress": 0.0, "scancontext": -1.0, "radvlad": -1.0, "fft-radvlad": -1.0}.get(method, -1e6)
    assert pr.threshold(None) <= lowest  # cosines reach down to -1 (0 for XPRESS), distances far below
    assert pr.threshold(0.5) == 0.5
