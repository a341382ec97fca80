"""Runs over several sessions: ``multi_session`` (each sequence alone, then inter-session loops join
them into one pose graph) and ``localize`` (a new session placed in the map of such a run)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..config import XpressSlamConfig
from ..errors import XpressSlamError
from ..evaluation.trajectory import gps_reference, position_errors
from ..io.multisession_results import read_map, write_localization_run, write_multisession_run
from ..io.run_folder import RunFolder
from ..multisession.core import MultiSessionMapper, MultiSessionResult, SessionKeyframes, judge, session_keyframes
from ..multisession.localize import LocalizationResult, errors_to_map, localize as localize_session
from ..pipeline import SlamPipeline, SlamResult
from ..types import Sequence, Trajectory
from ..odometry.timed import TIMING_KEY, with_found_timing
from .base import QUIET, ConfigLike, Monitor, as_config, open_window
from .single import DEFAULT_OUT


@dataclass
class MultiSessionRun:
    """A multi-session map: the joint result (sessions, inter-session loops, anchoring) and its run folder."""

    result: MultiSessionResult
    run_dir: Path


@dataclass
class LocalizeRun:
    """A relocalisation: the placed session (first fix, errors) and its run folder."""

    sequence_name: str
    result: LocalizationResult
    run_dir: Path


def multi_session(dataset_dirs: list[str | Path], config: ConfigLike = None, out: str | Path = DEFAULT_OUT,
                  format: str | None = None, jump: int = 0, monitor: Monitor = QUIET) -> MultiSessionRun:
    """Each sequence alone (odometry, its own loops and graph), then the inter-session loops and the joint
    graph (the first session fixes the frame); writes ``out/<a>+<b>+.../run/<time>/`` with its map.npz."""
    cfg, paths = as_config(config), [Path(p) for p in dataset_dirs]
    names = [p.name for p in paths]
    if len(set(names)) < len(names):
        raise XpressSlamError(f"the sessions need distinct folder names (got {', '.join(names)})")
    folder = RunFolder.create(out, "+".join(names), "run")
    try:
        seqs, results, kfs = [], [], []
        for p in paths:
            seq, result, kf = _run_session(p, cfg, format, jump, monitor)
            seqs.append(seq)
            results.append(result)
            kfs.append(kf)
        total = sum(len(kfs[q]) * q for q in range(1, len(kfs)))
        with monitor.progress("inter-session loops", total, "queries/s") as advance:
            ms = MultiSessionMapper(cfg).run(results, kfs, seqs, progress=advance)
        run_dir = write_multisession_run(out, ms, cfg, folder)
    except BaseException:
        folder.abandon()
        raise
    return MultiSessionRun(ms, run_dir)


def localize(map_dir: str | Path, dataset_dir: str | Path, config: ConfigLike = None,
             out: str | Path = DEFAULT_OUT, format: str | None = None, jump: int = 0,
             monitor: Monitor = QUIET) -> LocalizeRun:
    """Place the session in ``dataset_dir`` in the map of the multi-session run ``map_dir`` without changing
    the map: first fix from inter-session place recognition + ICP, then odometry re-anchored by further
    loops. With the simulator's truth the loops are judged and the error to the map computed; with GPS,
    the position error over time. Writes ``out/<sequence>/localize/<time>/``."""
    cfg, map_dir = as_config(config), Path(map_dir)
    map_kf, alignment, origin = read_map(map_dir)
    seq, result, kf = _run_session(Path(dataset_dir), cfg, format, jump, monitor)
    loc = localize_session(map_kf, kf, result.odometry, cfg)
    if result.ground_truth is not None and map_kf.true_poses is not None:  # simulator: judge the loops
        truth = result.ground_truth.se2()
        for c in loc.candidates:
            judge(c, map_kf.true_poses[c.match_keyframe], truth[c.query_frame], cfg)
        loc.map_errors_m = errors_to_map(loc.trajectory, result.ground_truth, map_kf)
    enu, ref, loc.errors_m = localization_errors(loc, seq, alignment, origin, cfg)
    run_dir = write_localization_run(out, loc, cfg, map_dir, enu, ref)
    return LocalizeRun(seq.name, loc, run_dir)


def _run_session(path: Path, cfg: XpressSlamConfig, format: str | None, jump: int,
                 monitor: Monitor) -> tuple[Sequence, SlamResult, SessionKeyframes]:
    """One session alone (odometry, its own loops and graph) and its keyframes for inter-session matching."""
    seq = with_found_timing(open_window(path, cfg.dataset, format, jump), cfg)
    with monitor.progress(f"slam {seq.name}", len(seq)) as advance:
        result = SlamPipeline(cfg).run(seq, progress=advance)
    result.timing = seq.metadata.get(TIMING_KEY)
    if result.interrupted:
        raise KeyboardInterrupt
    with monitor.progress(f"keyframes {seq.name}", len(result.keyframe_points), "keyframes/s") as advance:
        kf = session_keyframes(result, seq, cfg, advance)
    return seq, result, kf


def localization_errors(loc: LocalizationResult, sequence: Sequence, alignment: np.ndarray | None,
                        origin: tuple[float, float] | None, cfg: XpressSlamConfig
                        ) -> tuple[Trajectory | None, Trajectory | None, np.ndarray | None]:
    """(ENU trajectory, GPS reference, per-frame error m with NaN where GPS is missing) or Nones."""
    gps = getattr(sequence, "gps", None)
    if alignment is None or gps is None or len(gps) < 2 or not len(loc.trajectory):
        return None, None, None
    enu = loc.trajectory.transformed(alignment)
    enu.frame = "enu"
    ref = gps_reference(gps, origin, enu.stamps_ns, cfg.evaluation)
    return enu, ref, position_errors(enu, ref)
