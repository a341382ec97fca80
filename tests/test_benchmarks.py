"""The benchmarks' own logic (not their numbers): a cached simulated sequence is reused only while it
was made by the same simulator from the same scenario config."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture()
def slam_targets(monkeypatch):
    monkeypatch.syspath_prepend(str(BENCHMARKS))
    module = importlib.import_module("slam_targets")
    yield module
    sys.modules.pop("slam_targets", None)


def test_slam_targets_resimulates_when_the_scenario_or_simulator_changes(slam_targets, tmp_path, monkeypatch):
    import xpress_slam.simulation as simulation
    from xpress_slam.simulation.scenarios import SCENARIOS

    made = []

    def fake_simulate(scenario, folder, seed=0):
        made.append((scenario, seed))
        Path(folder).mkdir(parents=True)
        (Path(folder) / "frame.png").write_text("x")
        return Path(folder)

    monkeypatch.setattr(simulation, "simulate_to_folder", fake_simulate)
    slam_targets.ensure_sequence(tmp_path, "small_loop")
    slam_targets.ensure_sequence(tmp_path, "small_loop")
    assert made == [("small_loop", 0)]  # the second call reuses the first's sequence

    changed = SCENARIOS["small_loop"].model_copy(update={"n_frames": 79})
    monkeypatch.setitem(SCENARIOS, "small_loop", changed)
    slam_targets.ensure_sequence(tmp_path, "small_loop")
    assert made == [("small_loop", 0)] * 2  # a changed scenario config is simulated again
    slam_targets.ensure_sequence(tmp_path, "small_loop", seed=1)
    assert made[-1] == ("small_loop", 1)

    # a changed simulator source is simulated again too
    key = slam_targets.simulation_key("small_loop")
    monkeypatch.setattr(slam_targets, "SIMULATOR_SOURCES", slam_targets.SIMULATOR_SOURCES[1:])
    assert slam_targets.simulation_key("small_loop") != key
