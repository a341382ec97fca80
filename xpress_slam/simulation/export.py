"""Write a simulated sequence to disk in the MOANA layout (through ``MoanaWriter`` only)."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Callable

from ..datasets.moana import MoanaWriter
from .config import SimulationConfig
from .scenarios import get_scenario
from .simulator import SimulatedSequence, simulate

log = logging.getLogger(__name__)


def write_sequence(sim: SimulatedSequence, out_dir: str | Path, progress: Callable[[int], Any] | None = None,
                   writer: MoanaWriter | None = None) -> Path:
    """Render every frame of ``sim`` into ``out_dir`` (must be empty or absent); returns the folder."""
    writer = writer or MoanaWriter(out_dir)
    for i in range(len(sim)):
        writer.add_frame(int(sim.stamps_ns[i]), sim.render(i))
        if progress is not None:
            progress(1)
    return writer.finish(sim.settings, gps=sim.gps, ground_truth=sim.ground_truth,
                         geodetic_origin=sim.geodetic_origin, metadata=sim.metadata)


def simulate_to_folder(scenario: str | SimulationConfig, out_dir: str | Path, seed: int = 0,
                       n_frames: int | None = None, overrides: dict[str, Any] | None = None,
                       progress: Callable[[int], Any] | None = None) -> Path:
    """Simulate a preset (or config) with overrides and write it in the MOANA layout; returns the folder.

    The folder is checked before anything is simulated: a non-empty one raises ``XpressSlamError``.
    """
    cfg = get_scenario(scenario, overrides)
    writer = MoanaWriter(out_dir)
    sim = simulate(cfg, seed=seed, n_frames=n_frames)
    log.info("simulating %s: %d frames, seed %d -> %s", cfg.name, len(sim), seed, out_dir)
    return write_sequence(sim, out_dir, progress=progress, writer=writer)
