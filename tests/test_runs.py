"""``xpress_slam.runs``: every run kind is a function that writes its run folder and returns its result
data, without the CLI (typer is not even imported)."""

from __future__ import annotations

import json
import subprocess
import sys
from contextlib import contextmanager

from xpress_slam import runs
from xpress_slam.config import load_config

FAST = {"backend": {"candidates": {"recent_window_frames": 30}, "verification_workers": 0},
        "dataset": {"max_frames": 30}}


def test_the_runs_library_does_not_import_the_cli():
    code = "import sys, xpress_slam.runs; assert 'typer' not in sys.modules and 'xpress_slam.cli' not in sys.modules"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


def test_slam_returns_what_it_wrote(small_sequence_dir, tmp_path):
    run = runs.slam(small_sequence_dir, load_config(None, FAST), out=tmp_path, jump=2)
    assert run.run_dir.parent == tmp_path / small_sequence_dir.name / "run"
    metrics = json.loads((run.run_dir / "metrics.json").read_text())
    assert run.result.n_frames == metrics["n_frames"] == 28 == run.sequence_frames  # frames 2..29
    assert not run.interrupted and not (run.run_dir / "checkpoint.pkl").exists()
    loops = (run.run_dir / "loops.csv").read_text().splitlines()
    assert len(loops) == 1 + len(run.result.candidates)


def test_odometry_stops_when_the_monitor_asks(small_sequence_dir, tmp_path):
    """A stop request after frame 4 (as Ctrl-C in the CLI): the trajectory of frames 0..4, marked interrupted."""
    @contextmanager
    def stop_at_frame_4():
        yield lambda i=None: i == 4

    run = runs.odometry(small_sequence_dir, load_config(None, FAST), out=tmp_path,
                        monitor=runs.Monitor(interrupt=stop_at_frame_4))
    assert run.result.interrupted and len(run.result.trajectory) == 5 and run.sequence_frames == 30
    assert json.loads((run.run_dir / "metrics.json").read_text())["interrupted"] is True
    assert run.metrics is not None and run.metrics.n_frames_used == 5  # scored against the GPS
