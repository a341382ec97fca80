"""``xpress-slam run A B [C ...]`` (one multi-session map; its table, called by ``run``) and
``xpress-slam localize``: parsing and printing around ``xpress_slam.runs``."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.table import Table

from .. import runs
from ..config import load_config
from ..io.report import fmt
from ..multisession.core import MultiSessionResult
from .app import app, cli_monitor, console, frame_overrides, say
from .options import DEFAULT_OUT, ConfigOption, FormatOption, FramesOption, JumpOption, OutOption


def print_multi_session(run: runs.MultiSessionRun) -> None:
    console.print(multisession_table(run.result))
    say(console, "results in", f"{run.run_dir} (open report.html)", style="bold")


def multisession_table(ms: MultiSessionResult) -> Table:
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
                     f"{fmt(wrong)} wrong; ATE in map after aligning the first session alone")
    return table


LOCALIZATION_ROWS = (("first fix after keyframes", "first_fix_keyframe"), ("first fix after (s)", "first_fix_s"),
                     ("fixes", "n_fixes"), ("loops to the map accepted", "accepted"),
                     ("error RMSE (m)", "error_rmse_m"), ("error median (m)", "error_median_m"),
                     ("error max (m)", "error_max_m"), ("error to the map, median (m)", "map_error_median_m"),
                     ("error to the map, max (m)", "map_error_max_m"))
"""The rows of the relocalisation table: (label, key of ``LocalizationResult.summary()``)."""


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
    run = runs.localize(map_dir, dataset_dir, load_config(config, frame_overrides(frames, jump)), out, format, jump,
                        cli_monitor())
    s = run.result.summary()
    table = Table(title=f"relocalisation of {run.sequence_name}", header_style="bold")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for label, key in LOCALIZATION_ROWS:
        table.add_row(label, fmt(s[key]))
    console.print(table)
    say(console, "results in", run.run_dir, style="bold")
