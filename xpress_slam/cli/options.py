"""The options several commands share, defined once (typer ``Annotated`` types).

A command names them in its signature with their default, e.g.
``config: ConfigOption = None, out: OutOption = DEFAULT_OUT, frames: FramesOption = None``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

DEFAULT_OUT = Path("results")

DatasetArgument = Annotated[Path, typer.Argument(
    help="Sequence folder (MOANA layout, the simulator's, Pohang, ...).")]
RootArgument = Annotated[Path, typer.Argument(help="Folder whose sub-folders are sequences.")]
ConfigOption = Annotated[Optional[Path], typer.Option("--config", "-c", help="YAML file overriding the defaults.")]
FormatOption = Annotated[Optional[str], typer.Option("--format", "-f", help="Dataset reader; default: detect.")]
OutOption = Annotated[Path, typer.Option("--out", "-o", help="Root folder of run folders (never overwritten).")]
FramesOption = Annotated[Optional[int], typer.Option(
    "--frames", "--max-frames", "-n", min=1, help="Use only N frames (after --jump).")]
"""``--frames/-n N``: use N frames (``--max-frames`` is the older name of the same option)."""
JumpOption = Annotated[int, typer.Option("--jump", "-j", min=0, help="Start at this frame (0-based).")]
"""``--jump/-j K``: start at frame K (KISS-ICP's name)."""
WorkersOption = Annotated[Optional[int], typer.Option(
    "--workers", "-w", min=1, help="Local worker processes (default: one per core); 1 = everything in this "
    "process, one task after the other (debugging).")]
SchedulerOption = Annotated[Optional[str], typer.Option(
    "--scheduler", envvar="DASK_SCHEDULER_ADDRESS",
    help="Address of a running Dask scheduler (tcp://host:8786): the tasks go to its cluster.")]
TaskMemoryOption = Annotated[Optional[str], typer.Option(
    "--task-memory", help="Memory one task may use (e.g. 3GB; default 1GiB): Dask places tasks so that the "
    "workers' memory holds them.")]
