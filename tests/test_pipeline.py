"""End to end on a short simulated looped sequence: loop closure lowers the ATE, no wrong loop (judged by
its pose against ground truth), and the run folder holds what the issue lists."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from xpress_slam.config import load_config
from xpress_slam.errors import FrameReadError
from xpress_slam.io.slam_results import write_slam_run
from xpress_slam import pipeline as pipeline_module
from xpress_slam.pipeline import SlamPipeline


@pytest.fixture(scope="module")
def slam_result(small_slam):
    """The shared run (conftest): small_loop is 80 frames (~1.35 laps), its revisits ~55 frames after the
    first pass; keyframes every 2nd frame and a 30-frame recent window to find them."""
    return small_slam


def test_loop_closure_lowers_ate_without_wrong_loops(slam_result):
    _, res = slam_result
    assert res.n_frames == 80
    assert len(res.accepted) >= 1
    assert res.metrics_optimized.ate_rmse_m < res.metrics_odometry.ate_rmse_m
    assert res.ate_reduction_pct > 0
    assert res.n_wrong_loops == 0
    ev = res.loop_evaluation
    for c in res.accepted:  # every accepted loop has its true pose, within 10 m and 2 deg
        assert c.true_error_m <= 10.0 and c.true_error_deg <= 2.0 and c.wrong is False
        assert c.query_frame - c.match_frame >= 30  # outside the recent window
    assert ev.n_accepted == len(res.accepted) and ev.error_m_max <= 10.0
    assert ev.n_revisit_keyframes > 0 and 0.0 < ev.recall <= 1.0
    assert {c.result.decision for c in res.candidates} <= {"accepted", "rejected"}
    assert all(c.result.reason and c.result.gate for c in res.candidates)
    assert set(res.decisions()) <= {"accepted"} | {f"rejected: {c.result.gate}" for c in res.candidates}
    assert [lp.candidate for lp in res.loops] == [k for k, c in enumerate(res.candidates) if c.accepted]


@pytest.mark.slow
def test_verification_in_a_worker_process_gives_the_same_loops_as_in_order(slam_result, small_sequence):
    cfg, res = slam_result
    assert cfg.backend.verification_workers == 1  # the fixture ran with the worker
    inline = cfg.model_copy(deep=True)
    inline.backend.verification_workers = 0
    ref = SlamPipeline(inline).run(small_sequence)
    assert [(c.query_frame, c.match_frame, c.result.decision, c.result.reason) for c in res.candidates] == \
        [(c.query_frame, c.match_frame, c.result.decision, c.result.reason) for c in ref.candidates]
    assert [(lp.i, lp.j) for lp in res.loops] == [(lp.i, lp.j) for lp in ref.loops]
    np.testing.assert_allclose(res.optimized.params, ref.optimized.params, atol=1e-6)


@pytest.mark.slow
def test_a_broken_verification_worker_falls_back_to_this_process(slam_result, small_sequence, monkeypatch, caplog):
    from concurrent.futures import Future
    from concurrent.futures.process import BrokenProcessPool

    from xpress_slam.backend import loop_closure

    class Broken:  # a pool whose worker died (e.g. a script without a main guard under spawn)
        def submit(self, *args, **kwargs):
            f = Future()
            f.set_exception(BrokenProcessPool("the child crashed"))
            return f

        def shutdown(self, **kwargs):
            pass

    monkeypatch.setattr(loop_closure.LoopClosure, "_pool", lambda self: Broken())
    cfg, res = slam_result
    with caplog.at_level("WARNING"):
        again = SlamPipeline(cfg).run(small_sequence)
    assert "verifying in this process" in caplog.text
    assert [(c.query_frame, c.match_frame, c.result.decision) for c in again.candidates] == \
        [(c.query_frame, c.match_frame, c.result.decision) for c in res.candidates]
    np.testing.assert_allclose(again.optimized.params, res.optimized.params, atol=1e-6)


def test_result_summary_and_timings(slam_result):
    _, res = slam_result
    s = res.summary()
    assert s["n_loops_accepted"] == len(res.accepted)
    assert s["optimization"]["n_nodes"] == 80
    assert s["optimization"]["n_loop_factors"] == len(res.loops)
    for stage in ("read", "odometry", "descriptor", "retrieval", "verification", "optimization", "total"):
        assert s["timings_s"][stage] >= 0.0
    assert s["ate_reduction_pct"] == pytest.approx(
        100 * (1 - res.metrics_optimized.ate_rmse_m / res.metrics_odometry.ate_rmse_m))


def test_run_folder_contents(slam_result, tmp_path):
    cfg, res = slam_result
    run = write_slam_run(tmp_path, res, cfg)
    assert run.parent.parent.name == res.sequence_name and run.parent.name == "run"
    assert (run.parent / "latest").resolve() == run.resolve() and not (run / ".partial").exists()
    for name in ("odometry", "optimized", "gps_reference"):
        assert len((run / f"{name}.tum").read_text().splitlines()) >= 2
        assert (run / f"{name}.kitti").is_file() and (run / f"{name}_times.txt").is_file()
    for png in ("trajectories.png", "error_over_distance.png", "loop_candidates.png"):
        assert (run / png).stat().st_size > 1000
    with (run / "loops.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(res.candidates)
    assert sum(r["decision"] == "accepted" for r in rows) == len(res.accepted)
    assert all(r["gate"] for r in rows) and all(r["wrong"] in ("0", "1") for r in rows)
    g2o = (run / "graph.g2o").read_text().splitlines()
    assert sum(line.startswith("VERTEX_SE2") for line in g2o) == 80
    assert sum(line.startswith("EDGE_SE2") for line in g2o) == 79 + len(res.loops)
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["odometry"]["ate_rmse_m"] == pytest.approx(res.metrics_odometry.ate_rmse_m)
    assert metrics["optimized"]["ate_rmse_m"] == pytest.approx(res.metrics_optimized.ate_rmse_m)
    assert metrics["ate_reduction_pct"] > 0
    assert metrics["n_wrong_loops"] == 0 and metrics["loop_evaluation"]["n_accepted"] == len(res.accepted)
    assert sum(metrics["loops_by_gate"].values()) == len(res.candidates)
    again = load_config(run / "config.yaml")
    assert again.backend.candidates.recent_window_frames == 30
    # a second run never overwrites the first
    assert write_slam_run(tmp_path, res, cfg) != run


class _Broken:
    """A sequence whose frame 5 cannot be read (and only the first 20 frames)."""

    def __init__(self, seq):
        self._seq = seq
        self.name, self.settings, self.gps = seq.name, seq.settings, seq.gps
        self.ground_truth, self.geodetic_origin, self.metadata = seq.ground_truth, seq.geodetic_origin, {}
        self.stamps_ns = seq.stamps_ns[:20]

    def __len__(self):
        return 20

    def __getitem__(self, i):
        if i == 5:
            raise FrameReadError("frame 5 is corrupt")
        return self._seq[i]


def test_unreadable_frame_keeps_its_slot_and_backend_off_is_odometry(small_sequence):
    cfg = load_config(None, {"backend": {"enabled": False}})
    res = SlamPipeline(cfg).run(_Broken(small_sequence))
    assert res.n_frames == 20 and res.n_skipped == 1
    assert res.candidates == [] and res.loops == []
    np.testing.assert_allclose(res.optimized.xy, res.odometry.xy, atol=1e-6)


class _FailsAt(_Broken):
    """A sequence whose frame 3 raises an error that is not a read error (a bug in a reader)."""

    def __getitem__(self, i):
        if i == 3:
            raise RuntimeError("reader bug at frame 3")
        return self._seq[i]


def test_an_error_mid_run_leaves_no_frame_reading_thread(small_sequence):
    """The prefetching thread pool is shut down on the error path too (no live worker left behind,
    even while the traceback still holds the pipeline's frames)."""
    import threading

    assert pipeline_module.PREFETCH_FRAMES
    cfg = load_config(None, {"backend": {"enabled": False}})
    before = set(threading.enumerate())
    with pytest.raises(RuntimeError, match="reader bug") as excinfo:
        SlamPipeline(cfg).run(_FailsAt(small_sequence))
    left = [t for t in threading.enumerate() if t not in before and t.is_alive()]
    assert excinfo.value is not None and left == []
