"""Shared fixtures for every test module.

``small_sequence_dir`` (session scope)
    A short simulated sequence written in the MOANA layout to a temporary folder: the ``small_loop``
    preset (80 frames of 512 x 512 px at 6.5 m/px, maximum range 1664 m, blind zone 75 m, one frame
    per 2.5 s, each turn rendered from one pose: ``STILL``) sailing about 1.35 laps of a 1.1 km loop south of the single island, so the last
    ~25 frames revisit the start (true revisits within 50 m, more than 120 s apart). The island, an
    anchorage of re-drawn vessels, buoys and sea clutter are in view. ``gt_pose.csv`` holds 1 Hz
    GPS with metre-level noise; ``true_pose.csv`` the true ENU poses; ``radar_meta.yaml`` the radar
    settings, the geodetic origin and the simulator's summary. It takes about a second to make.

``distorted_sequence`` (session scope)
    The first 12 turns of ``small_loop`` rendered spoke by spoke (``sensor.intra_scan_motion``: each
    spoke from the ship's pose when it is swept, the ship turning up to 12 deg a turn), in memory
    (a ``SimulatedSequence``: ``.motion`` gives the true pose at any time).

``distorted_sequence_dir`` (session scope)
    The whole ``small_loop`` as the simulator renders it by default (spoke by spoke), in the MOANA layout.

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
STILL = {"sensor": {"intra_scan_motion": False}}
"""The shared fixture renders each turn from one pose: the tests built on it check the pipeline's steps and
bookkeeping against clean geometry; what the antenna's turn does is tested on ``distorted_sequence`` and
``distorted_sequence_dir`` (at 6.5 m/px, loops on distorted turns are 5-15 m off: docs/intra_scan_motion.md)."""


@pytest.fixture(scope="session")
def small_sequence_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from xpress_slam.simulation import simulate_to_folder

    return simulate_to_folder(SMALL_SCENARIO, tmp_path_factory.mktemp("sim") / SMALL_SCENARIO, seed=SMALL_SEED,
                              overrides=STILL)


@pytest.fixture(scope="session")
def small_sequence(small_sequence_dir: Path):
    from xpress_slam.datasets import open_sequence

    return open_sequence(small_sequence_dir)


@pytest.fixture(scope="session")
def distorted_sequence():
    from xpress_slam.simulation import simulate
    from xpress_slam.simulation.scenarios import get_scenario

    scenario = get_scenario(SMALL_SCENARIO, {"sensor": {"intra_scan_motion": True}})
    return simulate(scenario, seed=SMALL_SEED, n_frames=12)


@pytest.fixture(scope="session")
def distorted_sequence_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from xpress_slam.simulation import simulate_to_folder

    return simulate_to_folder(SMALL_SCENARIO, tmp_path_factory.mktemp("sim") / "distorted", seed=SMALL_SEED)


@pytest.fixture(scope="session")
def small_slam(small_sequence):
    from xpress_slam.config import load_config
    from xpress_slam.pipeline import SlamPipeline

    cfg = load_config(None, {"backend": {"candidates": {"recent_window_frames": 30}, "keyframes": {"every_frames": 2}}})
    return cfg, SlamPipeline(cfg).run(small_sequence)
