"""``xpress-slam run A B [C ...]`` (one multi-session map; called by ``run``) and ``xpress-slam localize``."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import typer
from rich.table import Table

from ..config import XpressSlamConfig, load_config
from ..errors import XpressSlamError
from ..io.report import fmt
from ..odometry.timed import TIMING_KEY, with_found_timing
from ..pipeline import SlamPipeline
from .app import app, console, frame_overrides, open_window, progress_bar
from .options import DEFAULT_OUT, ConfigOption, FormatOption, FramesOption, JumpOption, OutOption

log = logging.getLogger(__name__)


def _run_session(path: Path, cfg: XpressSlamConfig, format: str | None, jump: int):
    """One session alone (odometry, its own loops and graph) and its keyframes for inter-session matching."""
    from ..multisession.core import session_keyframes

    seq = with_found_timing(open_window(path, cfg.dataset, format, jump), cfg)
    with progress_bar(f"slam {seq.name}", len(seq)) as advance:
        result = SlamPipeline(cfg).run(seq, progress=advance)
    result.timing = seq.metadata.get(TIMING_KEY)
    if result.interrupted:
        raise KeyboardInterrupt
    with progress_bar(f"keyframes {seq.name}", len(result.keyframe_points), "keyframes/s") as advance:
        kf = session_keyframes(result, seq, cfg, advance)
    return seq, result, kf


def run_multi_session(paths: list[Path], cfg: XpressSlamConfig, out: Path, format: str | None = None,
                      jump: int = 0) -> Path:
    """Each sequence alone, then the inter-session loops and the joint graph; writes the run folder."""
    from ..io.multisession_results import write_multisession_run
    from ..io.run_folder import RunFolder
    from ..multisession.core import MultiSessionMapper

    names = [Path(p).name for p in paths]
    if len(set(names)) < len(names):
        raise XpressSlamError(f"the sessions need distinct folder names (got {', '.join(names)})")
    folder = RunFolder.create(out, "+".join(names), "run")
    try:
        seqs, results, kfs = [], [], []
        for p in paths:
            seq, result, kf = _run_session(Path(p), cfg, format, jump)
            seqs.append(seq)
            results.append(result)
            kfs.append(kf)
        total = sum(len(kfs[q]) * q for q in range(1, len(kfs)))
        with progress_bar("inter-session loops", total, "queries/s") as advance:
            ms = MultiSessionMapper(cfg).run(results, kfs, seqs, progress=advance)
        run_dir = write_multisession_run(out, ms, cfg, folder)
    except BaseException:
        folder.abandon()
        raise
    console.print(multisession_table(ms, run_dir))
    return run_dir


def multisession_table(ms, run_dir: Path | None = None) -> Table:
    table = Table(title=f"multi-session map of {len(ms.sessions)} sessions", header_style="bold")
    cols = ("session", "frames", "keyframes", "anchored", "inter-session loops", "intra loops", "ATE alone (m)",
            "ATE in map (m)")
    for c in cols:
        table.add_column(c, justify="left" if c == "session" else "right")
    for r in ms.session_rows():
        table.add_row(r["session"], fmt(r["frames"]), fmt(r["keyframes"]), fmt(r["anchored"]),
                      fmt(r["inter_session_loops"]), fmt(r["intra_session_loops"]), fmt(r["ate_alone_m"]),
                      fmt(r["ate_in_map_m"]))
    wrong = ms.n_wrong
    table.caption = (f"inter-session loops: {len(ms.accepted)} accepted of {len(ms.candidates)} candidates, "
                     f"{fmt(wrong)} wrong; ATE in map after aligning the first session alone"
                     + (f"; results in {run_dir}" if run_dir is not None else ""))
    return table


def localization_errors(loc, sequence, alignment: np.ndarray | None, origin, cfg: XpressSlamConfig):
    """(ENU trajectory, GPS reference, per-frame error m with NaN where GPS is missing) or Nones."""
    from ..evaluation.trajectory import gps_reference, position_errors

    gps = getattr(sequence, "gps", None)
    if alignment is None or gps is None or len(gps) < 2 or not len(loc.trajectory):
        return None, None, None
    enu = loc.trajectory.transformed(alignment)
    enu.frame = "enu"
    ref = gps_reference(gps, origin, enu.stamps_ns, cfg.evaluation)
    return enu, ref, position_errors(enu, ref)


@app.command("localize")
def localize_cmd(
    map_dir: Path = typer.Argument(..., help="Run folder of a multi-session run (it holds map.npz)."),
    dataset_dir: Path = typer.Argument(..., help="Sequence folder of the session to place in that map."),
    config: ConfigOption = None,
    out: OutOption = DEFAULT_OUT,
    format: FormatOption = None,
    frames: FramesOption = None, jump: JumpOption = 0,
) -> None:
    """Place a new session in an existing map without changing the map: first fix from inter-session
    place recognition + ICP, then odometry, re-anchored by further loops to the map. Reports the time
    and keyframes to the first fix and, with GPS, the position error over time.

    Writes localized.tum (map frame), localized_enu.tum, errors.csv, candidates.csv,
    localization_error.png and metrics.json into <out>/<sequence>/localize/<time>/.

    Example: xpress-slam localize results/island_expedition+single_island/run/latest data/single_island_day2
    """
    from ..io.multisession_results import read_map, write_localization_run
    from ..multisession.core import judge
    from ..multisession.localize import errors_to_map, localize

    cfg = load_config(config, frame_overrides(frames, jump))
    map_kf, alignment, origin = read_map(map_dir)
    seq, result, kf = _run_session(dataset_dir, cfg, format, jump)
    loc = localize(map_kf, kf, result.odometry, cfg)
    if result.ground_truth is not None and map_kf.true_poses is not None:  # simulator: judge the loops
        truth = result.ground_truth.se2()
        for c in loc.candidates:
            judge(c, map_kf.true_poses[c.match_keyframe], truth[c.query_frame], cfg)
        loc.map_errors_m = errors_to_map(loc.trajectory, result.ground_truth, map_kf)
    enu, ref, err = localization_errors(loc, seq, alignment, origin, cfg)
    loc.errors_m = err
    run_dir = write_localization_run(out, loc, cfg, map_dir, enu, ref)
    s = loc.summary()
    table = Table(title=f"relocalisation of {seq.name}", header_style="bold")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for label, key in (("first fix after keyframes", "first_fix_keyframe"), ("first fix after (s)", "first_fix_s"),
                       ("fixes", "n_fixes"), ("loops to the map accepted", "accepted"),
                       ("error RMSE (m)", "error_rmse_m"), ("error median (m)", "error_median_m"),
                       ("error max (m)", "error_max_m"), ("error to the map, median (m)", "map_error_median_m"),
                       ("error to the map, max (m)", "map_error_max_m")):
        table.add_row(label, fmt(s[key]))
    table.caption = f"results in {run_dir}"
    console.print(table)

