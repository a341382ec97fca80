"""CLI: ``xpress-slam run`` writes a run folder and a table; ``batch`` skips a broken sequence and
writes one summary; ``demo`` reuses a complete cached simulation; user errors are one line, exit 1."""

from __future__ import annotations

import csv
import shutil

import pytest
import yaml

from xpress_slam.runs import demo_cache as slam_cli
from xpress_slam.cli.app import main

FAST = {"backend": {"candidates": {"recent_window_frames": 30}}}


@pytest.fixture()
def fast_config(tmp_path):
    path = tmp_path / "fast.yaml"
    path.write_text(yaml.safe_dump(FAST))
    return path


def test_run_writes_run_folder(small_sequence_dir, fast_config, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["run", str(small_sequence_dir), "--config", str(fast_config), "--out", str(out), "-n", "40"])
    assert code == 0
    latest = out / small_sequence_dir.name / "run" / "latest"
    for name in ("optimized.tum", "odometry.kitti", "loops.csv", "graph.g2o", "metrics.json", "config.yaml",
                 "trajectories.png"):
        assert (latest / name).is_file(), name
    text = capsys.readouterr().out
    assert "odometry only" in text and "loop-closed" in text and "ATE RMSE" in text


@pytest.mark.slow
def test_batch_skips_a_broken_sequence(small_sequence_dir, fast_config, tmp_path, capsys):
    root = tmp_path / "root"
    root.mkdir()
    shutil.copytree(small_sequence_dir, root / "a_good")
    broken = root / "b_broken"
    shutil.copytree(small_sequence_dir, broken)
    (broken / "gt_pose.csv").write_text("this,is,not\nGPS\n")
    (root / "not_a_sequence").mkdir()
    out = tmp_path / "out"
    code = main(["batch", str(root), "--config", str(fast_config), "--out", str(out), "-n", "30"])
    assert code == 1  # a failed sequence is skipped, the others run, and the exit code says so
    summaries = [p for p in (out / "root" / "batch").glob("*/summary.csv") if p.parent.name != "latest"]
    assert len(summaries) == 1 and summaries[0].with_suffix(".md").is_file()
    rows = {r["sequence"]: r for r in csv.DictReader(summaries[0].open())}
    assert set(rows) == {"a_good", "b_broken", "not_a_sequence"}  # a folder left out is named (issue 28 item 3)
    assert rows["a_good"]["status"] == "ok" and rows["b_broken"]["status"] == "failed"
    assert rows["not_a_sequence"]["status"] == "skipped"
    assert "gt_pose.csv" in rows["b_broken"]["error"]
    assert (out / "a_good" / "run" / "latest" / "metrics.json").is_file()
    assert "b_broken skipped" in capsys.readouterr().out


def test_demo_reuses_complete_cache(small_sequence_dir, tmp_path, monkeypatch, capsys):
    cache = tmp_path / "cache" / "demo-0"
    cache.mkdir(parents=True)
    shutil.copytree(small_sequence_dir, cache / "demo")
    (cache / ".complete").write_text(f"demo seed=0 frames=None cache={slam_cli.DEMO_CACHE_VERSION}\n")
    monkeypatch.setattr(slam_cli, "demo_cache_dir", lambda seed, n: cache)

    def no_simulation(*args, **kwargs):
        raise AssertionError("a complete cache must not be simulated again")

    monkeypatch.setattr("xpress_slam.simulation.simulate_to_folder", no_simulation)
    cfg = tmp_path / "c.yaml"
    cfg.write_text(yaml.safe_dump({**FAST, "dataset": {"max_frames": 20}}))
    code = main(["demo", "--out", str(tmp_path / "out"), "--config", str(cfg)])
    assert code == 0
    assert "using the simulated sequence" in capsys.readouterr().err
    assert (tmp_path / "out" / "demo" / "run" / "latest" / "metrics.json").is_file()


def test_demo_simulates_again_over_a_cache_of_an_older_version(small_sequence_dir, tmp_path, monkeypatch):
    cache = tmp_path / "cache" / "demo-0"
    cache.mkdir(parents=True)
    shutil.copytree(small_sequence_dir, cache / "demo")
    (cache / ".complete").write_text("demo seed=0 frames=None\n")  # written before cache versions
    calls = []

    def fake_simulation(scenario, folder, **kwargs):
        calls.append(folder)
        shutil.copytree(small_sequence_dir, folder)
        return folder

    monkeypatch.setattr("xpress_slam.simulation.simulate_to_folder", fake_simulation)
    folder = slam_cli.ensure_demo_sequence(cache, 0, None)
    assert calls == [cache / "demo"] and folder == cache / "demo"
    assert f"cache={slam_cli.DEMO_CACHE_VERSION}" in (cache / ".complete").read_text()
    assert slam_cli.ensure_demo_sequence(cache, 0, None) == folder and len(calls) == 1  # now reused


def test_missing_dataset_is_one_line_error(tmp_path, capsys):
    code = main(["run", str(tmp_path / "nowhere")])
    assert code == 1
    err = capsys.readouterr().err
    assert "nowhere" in err and "Traceback" not in err
