"""The demo: simulate the default scenario once into a cache folder, then run SLAM on it."""

from __future__ import annotations

import logging
import os
import shutil
from pathlib import Path

from .base import QUIET, ConfigLike, Monitor
from .single import DEFAULT_OUT, SlamRun, slam

log = logging.getLogger(__name__)

DEMO_CACHE_VERSION = 3
"""Bumped when simulated sequences change (2: radar_meta.yaml declares the pulse length; 3: the demo
route is a hairpin out to open water); an older cached demo sequence is simulated again."""

CACHE_ENV = "XPRESS_SLAM_CACHE"
"""Environment variable naming the folder of the demo's simulated sequences (default: the user cache
folder, ``$XDG_CACHE_HOME/xpress_slam`` or ``.cache/xpress_slam`` in the home folder)."""


def demo(out: str | Path = DEFAULT_OUT, seed: int = 0, frames: int | None = None, config: ConfigLike = None,
         monitor: Monitor = QUIET) -> SlamRun:
    """Simulate the default scenario (``frames`` of it, or all) unless the cache holds it, then SLAM on it."""
    folder = ensure_demo_sequence(demo_cache_dir(seed, frames), seed, frames, monitor)
    return slam(folder, config, out, monitor=monitor)


def cache_root() -> Path:
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = Path(os.environ["XDG_CACHE_HOME"]) if os.environ.get("XDG_CACHE_HOME") else Path.home() / ".cache"
    return base / "xpress_slam"


def demo_cache_dir(seed: int, n_frames: int | None) -> Path:
    suffix = f"-{n_frames}" if n_frames else ""
    return cache_root() / f"demo-{seed}{suffix}"


def ensure_demo_sequence(cache: Path, seed: int, n_frames: int | None, monitor: Monitor = QUIET) -> Path:
    """Simulate the default scenario into ``cache/<scenario>`` unless a complete copy is already there.

    A ``.complete`` marker is written only after the simulation finished, so an interrupted one is
    simulated again from scratch.
    """
    from ..simulation import DEFAULT_SCENARIO, SCENARIOS, simulate_to_folder

    folder = cache / DEFAULT_SCENARIO
    marker = cache / ".complete"
    if marker.is_file() and folder.is_dir() and f"cache={DEMO_CACHE_VERSION}" in marker.read_text().split():
        log.info("using the simulated sequence in %s", folder)
        return folder
    if folder.exists():
        shutil.rmtree(folder)  # an interrupted simulation of ours
    cache.mkdir(parents=True, exist_ok=True)
    total = n_frames or SCENARIOS[DEFAULT_SCENARIO].n_frames
    with monitor.progress(f"simulating {DEFAULT_SCENARIO}", total) as advance:
        folder = Path(simulate_to_folder(DEFAULT_SCENARIO, folder, seed=seed, n_frames=n_frames, progress=advance))
    marker.write_text(f"{DEFAULT_SCENARIO} seed={seed} frames={n_frames} cache={DEMO_CACHE_VERSION}\n")
    return folder
