"""``xpress-slam info DATASET``: what a dataset folder holds, as the readers see it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from ..errors import DataError, FrameReadError
from ..io.tables import fmt
from .app import app, console, progress_bar, say


@app.command("info")
def info_command(
    dataset: Path = typer.Argument(..., help="Sequence folder (or .bag file / ROS2 bag folder)."),
    format: Optional[str] = typer.Option(None, "--format", "-f", help="Force a reader: moana, pohang, rosbag, folder."),
    config: Optional[Path] = typer.Option(None, "--config", "-c", help="YAML config (its dataset: section is used)."),
    check: bool = typer.Option(False, "--check", help="Read every frame and count the unreadable ones "
                               "(exit code 1 if there are any)."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON instead of a table."),
    calibrate: bool = typer.Option(False, "--calibrate", help="Also find the radar's timing from the first turns "
                                   "(intra-scan motion, rotation sense, stamp moment), as a run would."),
) -> None:
    """Show the detected format, frames, duration, frame rate, image size, resolution and GPS coverage.

    Examples:  xpress-slam info data/island01    xpress-slam info run.bag --format rosbag --check
    xpress-slam info data/island01 --calibrate
    """
    from ..config import load_config
    from ..datasets import guess_format, open_sequence, summarize

    full = load_config(config)
    cfg = full.dataset
    name = format or (cfg.format if cfg.format != "auto" else None) or guess_format(dataset)
    sequence = open_sequence(dataset, cfg, format=name)
    info = summarize(sequence, name)
    if calibrate:
        info.extra.update(_timing_rows(sequence, full))
    bad: list[tuple[int, str]] = []
    if check:
        with progress_bar("reading frames", len(sequence)) as advance:
            for i in range(len(sequence)):
                try:
                    sequence[i]
                except FrameReadError as exc:
                    bad.append((i, str(exc)))
                advance()
        info.extra["unreadable_frames"] = len(bad)
    if as_json:
        console.print_json(json.dumps({**info.__dict__}, default=str))
        _fail_on_unreadable(bad, len(sequence), dataset)
        return
    console.print(_info_table(info, dataset))
    for i, msg in bad[:10]:
        say(console, f"unreadable frame {i}:", msg, style="yellow")
    _fail_on_unreadable(bad, len(sequence), dataset)


def _info_table(info, dataset: Path) -> Table:
    """The summary as a two-column table (the reader's extras after the common items)."""
    table = Table(title=f"{info.name}  ({dataset})", show_header=True, header_style="bold")
    table.add_column("item")
    table.add_column("value")
    rows = [
        ("format", info.format),
        ("frames", str(info.n_frames)),
        ("duration", f"{info.duration_s:.1f} s"),
        ("frame rate", f"{info.frame_rate_hz:.3f} Hz"),
        ("image size", f"{info.image_size_px} x {info.image_size_px} px"),
        ("resolution", f"{info.resolution_m:.4g} m/px"),
        ("max range", f"{info.max_range_m:.0f} m"),
        ("GPS fixes", f"{info.n_gps} ({info.extra['gps_rate_hz']:.2f} Hz), {info.extra['gps_fixes_inside']} "
                      "during the frames"),
        ("GPS coverage", f"{100 * info.gps_coverage:.1f} % of frames"),
        ("GPS max gap", f"{info.gps_max_gap_s:.1f} s ({info.extra['gps_n_gaps']} gaps > "
                        f"{fmt(info.extra['gps_gap_threshold_s'])} s)"
                        + "".join(f"; {g['length_s']:.1f} s at +{g['start_s']:.1f} s" for g in info.extra["gps_gaps"])),
    ]
    shown = {"gps_rate_hz", "gps_n_gaps", "gps_gap_threshold_s", "gps_fixes_inside", "gps_gaps"}
    for key, value in info.extra.items():
        if key in shown or (key == "format" and value == info.format):  # each fact once, in one style
            continue
        rows.append((key.replace("_", " "), fmt(value)))
    for key, value in rows:
        table.add_row(key, value)
    return table


def _timing_rows(sequence, config) -> dict[str, str]:
    """What a run would use for the radar's timing: each item's value, source and the calibration's
    confidence, and the gain it measured (``odometry.timed``)."""
    from ..odometry.timed import TIMING_KEY, with_found_timing

    record = with_found_timing(sequence, config).metadata[TIMING_KEY]
    cal = record["calibration"]
    rows = {}
    for item, source in record["source"].items():
        conf = f", confidence {cal['confidence'][item]:.2f}" if cal else ""
        rows[f"timing: {item}"] = f"{record[item]} ({source}{conf})"
    if cal:
        rows["timing: calibration"] = (f"shear gain {cal['scores']['shear_gain']:+.2f} +- "
                                       f"{cal['scores']['shear_gain_se']:.2f} from {cal['n_turns']} turns")
    return rows


def _fail_on_unreadable(bad: list[tuple[int, str]], n: int, dataset: Path) -> None:
    if bad:
        raise DataError(f"{len(bad)} of {n} frames are unreadable (first: frame {bad[0][0]})", dataset)
