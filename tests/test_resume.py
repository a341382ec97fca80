"""Interrupts keep what is done, and a resumed run ends exactly as the uninterrupted one."""

from __future__ import annotations

import json
import os
import pickle
import signal

import numpy as np
import pytest
import yaml

from xpress_slam.checkpoint import JournaledGraph, dumps_state, loads_state
from xpress_slam.cli.app import main
from xpress_slam.config import XpressSlamConfig
from xpress_slam.pipeline import SlamPipeline

STOP_AT = 39


@pytest.fixture(scope="module")
def full_and_resumed(small_slam, small_sequence):
    """The shared uninterrupted run (conftest; keyframes every 2nd frame, loops from frame ~55, the
    verification in a worker process), the same run stopped after frame STOP_AT, and that one resumed."""
    cfg, full = small_slam
    part = SlamPipeline(cfg).run(small_sequence, stop=lambda i: i == STOP_AT)
    resumed = SlamPipeline(cfg).run(small_sequence, resume=part.checkpoint)
    return full, part, resumed


@pytest.mark.slow
def test_interrupted_run_keeps_what_is_done(full_and_resumed):
    full, part, _ = full_and_resumed
    assert part.interrupted and part.checkpoint is not None and part.n_frames == STOP_AT + 1
    np.testing.assert_allclose(part.odometry.x, full.odometry.x[:STOP_AT + 1], atol=1e-9)
    assert part.summary()["interrupted"] is True and part.metrics_odometry is not None
    assert len(part.optimized) == STOP_AT + 1


@pytest.mark.slow
def test_resumed_run_equals_the_uninterrupted_one(full_and_resumed):
    """Same poses to 1e-6 m, same candidates, decisions and loops."""
    full, _, resumed = full_and_resumed
    assert not resumed.interrupted and resumed.resumed_from_frame == STOP_AT + 1
    assert len(full.loops) >= 1  # else the test would not test the loop state
    for a, b in ((full.odometry, resumed.odometry), (full.optimized, resumed.optimized)):
        np.testing.assert_array_equal(a.stamps_ns, b.stamps_ns)
        np.testing.assert_allclose(np.c_[a.x, a.y], np.c_[b.x, b.y], atol=1e-6)
        np.testing.assert_allclose(a.yaw, b.yaw, atol=1e-9)
    assert [(lp.i, lp.j) for lp in full.loops] == [(lp.i, lp.j) for lp in resumed.loops]
    assert full.decisions() == resumed.decisions()
    assert [(c.query_frame, c.match_frame) for c in full.candidates] == \
        [(c.query_frame, c.match_frame) for c in resumed.candidates]


def test_resume_on_turns_with_intra_scan_motion_equals_the_uninterrupted_run(distorted_sequence):
    """Each turn's motion during the antenna's turn is part of the odometry's state a checkpoint holds."""
    cfg = XpressSlamConfig()
    assert distorted_sequence.settings.intra_scan_motion
    full = SlamPipeline(cfg).run(distorted_sequence)
    part = SlamPipeline(cfg).run(distorted_sequence, stop=lambda i: i == 6)
    resumed = SlamPipeline(cfg).run(distorted_sequence, resume=part.checkpoint)
    assert part.n_frames == 7 and resumed.n_frames == full.n_frames == 12
    for a, b in ((full.odometry, resumed.odometry), (full.optimized, resumed.optimized)):
        np.testing.assert_allclose(np.c_[a.x, a.y], np.c_[b.x, b.y], atol=1e-6)
        np.testing.assert_allclose(a.yaw, b.yaw, atol=1e-9)
    assert full.keyframes == resumed.keyframes


@pytest.mark.slow
def test_checkpoint_of_another_sequence_is_refused(small_sequence, small_slam, full_and_resumed):
    from xpress_slam.errors import XpressSlamError
    from tests.test_gaps import FrameSubset

    cfg, _ = small_slam
    _, part, _ = full_and_resumed
    shorter = FrameSubset(small_sequence, range(60))
    with pytest.raises(XpressSlamError, match="checkpoint is of other frames"):
        SlamPipeline(cfg).run(shorter, resume=part.checkpoint)
    with pytest.raises(XpressSlamError, match="not a readable checkpoint"):
        SlamPipeline(cfg).run(small_sequence, resume=b"garbage")
    other = XpressSlamConfig.model_validate({"odometry": {"min_points": 40}})
    with pytest.raises(XpressSlamError, match="another config"):
        SlamPipeline(other).run(small_sequence, resume=part.checkpoint)


def test_journaled_graph_pickles_by_replay():
    from xpress_slam.backend.pose_graph import PoseGraph
    from xpress_slam.geometry import se2

    graph = JournaledGraph(PoseGraph())
    for k in range(4):
        graph.add_pose(se2(10.0 * k, 0.0, 0.0))
        if k:
            graph.add_odometry(k - 1, k, se2(10.0, 0.0, 0.0))
    graph.add_loop(0, 3, se2(29.0, 0.0, 0.0))
    copy = loads_state(dumps_state(graph))
    assert copy.n_poses == 4 and copy.n_loops == 1
    np.testing.assert_allclose(copy.optimize().poses, graph.optimize().poses, atol=1e-9)
    with pytest.raises(ValueError, match="another version"):
        loads_state(pickle.dumps({"version": -1}))


@pytest.mark.slow
def test_cli_ctrl_c_then_resume_equals_an_uninterrupted_run(small_sequence_dir, tmp_path, monkeypatch, capsys):
    """A real SIGINT (sent while frame 10 is read) stops the run after a frame with one line and exit 130;
    ``run --resume`` then writes the same poses and loops as a run never interrupted."""
    from xpress_slam.datasets.base import ImageFolderSequence

    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump({"backend": {"candidates": {"recent_window_frames": 20},
                                               "verification_workers": 0}}))
    args = [str(small_sequence_dir), "--config", str(cfg), "-n", "36"]
    assert main(["run", *args, "--out", str(tmp_path / "full")]) == 0
    real = ImageFolderSequence.__getitem__

    def read(self, index):
        if index == 10:
            os.kill(os.getpid(), signal.SIGINT)
        return real(self, index)

    monkeypatch.setattr(ImageFolderSequence, "__getitem__", read)
    out = tmp_path / "out"
    assert main(["run", *args, "--out", str(out)]) == 130
    err = " ".join(capsys.readouterr().err.split())
    assert "Ctrl-C: stopping after this frame" in err and "continue with: xpress-slam run --resume" in err
    kind = out / small_sequence_dir.name / "run"
    assert not (kind / "latest").exists()  # 'latest' names complete runs only
    (run,) = [p for p in kind.iterdir() if p.is_dir()]
    assert f"--resume {run}" in err
    metrics = json.loads((run / "metrics.json").read_text())
    assert metrics["interrupted"] and metrics["resumable"] and 9 <= metrics["n_frames"] <= 12
    assert (run / "checkpoint.pkl").is_file()
    monkeypatch.setattr(ImageFolderSequence, "__getitem__", real)

    assert main(["run", "--resume", str(run)]) == 0
    assert not (run / "checkpoint.pkl").exists()
    assert (kind / "latest").resolve() == run
    full = (tmp_path / "full" / small_sequence_dir.name / "run" / "latest").resolve()
    for name in ("odometry.tum", "optimized.tum"):
        a, b = np.loadtxt(full / name), np.loadtxt(run / name)
        assert a.shape == b.shape == (36, 8)
        np.testing.assert_allclose(a[:, 1:3], b[:, 1:3], atol=1e-6)
    loops = [json.loads((d / "metrics.json").read_text())["n_loops_in_graph"] for d in (full, run)]
    assert loops[0] == loops[1]
    assert json.loads((run / "metrics.json").read_text())["interrupted"] is False
