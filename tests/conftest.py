"""Shared fixtures for every test module.

``small_sequence_dir`` (session scope)
    A short simulated sequence written in the MOANA layout to a temporary folder: the ``small_loop``
    preset (80 frames of 512 x 512 px at 6.5 m/px, maximum range 1664 m, blind zone 75 m, one frame
    per 2.5 s) sailing about 1.35 laps of a 1.1 km loop south of the single island, so the last
    ~25 frames revisit the start (true revisits within 50 m, more than 120 s apart). The island, an
    anchorage of re-drawn vessels, buoys and sea clutter are in view. ``gt_pose.csv`` holds 1 Hz
    GPS with metre-level noise; ``true_pose.csv`` the true ENU poses; ``radar_meta.yaml`` the radar
    settings, the geodetic origin and the simulator's summary. It takes about a second to make.

``small_sequence`` (session scope)
    That folder opened with ``xpress_slam.datasets.open_sequence``: ``len() == 80``,
    ``.ground_truth`` (ENU, same stamps as the frames), ``.gps``, ``.settings``, ``.geodetic_origin``.

``small_slam`` (session scope)
    ``(config, SlamResult)`` of the SLAM pipeline on ``small_sequence`` with the defaults but dense
    keyframes (every 2nd frame) and a 30-frame recent window, so that its revisits ~55 frames after
    the first pass are found; verification in a worker process (the default). Shared, read-only.
"""

from __future__ import annotations

from pathlib import Path

import pytest

SMALL_SCENARIO = "small_loop"
SMALL_SEED = 0


@pytest.fixture(scope="session")
def small_sequence_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from xpress_slam.simulation import simulate_to_folder

    return simulate_to_folder(SMALL_SCENARIO, tmp_path_factory.mktemp("sim") / SMALL_SCENARIO, seed=SMALL_SEED)


@pytest.fixture(scope="session")
def small_sequence(small_sequence_dir: Path):
    from xpress_slam.datasets import open_sequence

    return open_sequence(small_sequence_dir)


@pytest.fixture(scope="session")
def small_slam(small_sequence):
    from xpress_slam.config import load_config
    from xpress_slam.pipeline import SlamPipeline

    cfg = load_config(None, {"backend": {"candidates": {"recent_window_frames": 30}, "keyframes": {"every_frames": 2}}})
    return cfg, SlamPipeline(cfg).run(small_sequence)
