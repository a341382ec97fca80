"""The typer app, logging set-up, and the one error handler of the CLI.

Command modules add themselves with ``@app.command()``; ``main()`` imports them all, runs the app,
and turns an ``XpressSlamError`` into one red line and exit code 1 (no traceback).
"""

from __future__ import annotations

import importlib
import logging
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import typer
from rich.console import Console
from rich.logging import RichHandler
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from ..errors import XpressSlamError

app = typer.Typer(
    name="xpress-slam",
    help="Radar-only SLAM for ships: X-band radar odometry, XPRESS place recognition, loop closure.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console()
err_console = Console(stderr=True)

COMMAND_MODULES = ("config_cmd", "simulate", "odometry", "pr_eval", "info", "slam")


def setup_logging(verbose: bool = False) -> None:
    root = logging.getLogger()
    for h in list(root.handlers):
        root.removeHandler(h)
    handler = RichHandler(console=err_console, show_time=False, show_path=False, markup=False)
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO, format="%(message)s", handlers=[handler])


@app.callback()
def _root(verbose: bool = typer.Option(False, "--verbose", "-v", help="Debug logging.")) -> None:
    setup_logging(verbose)


@contextmanager
def progress_bar(description: str, total: int | None) -> Iterator[callable]:
    """A rich progress bar; yields ``advance(n=1)``."""
    columns = [TextColumn("[bold blue]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), TimeRemainingColumn()]
    with Progress(*columns, console=err_console, transient=False) as progress:
        task = progress.add_task(description, total=total)
        yield lambda n=1: progress.advance(task, n)


def out_dir_option(default: str = "results") -> Path:
    return typer.Option(Path(default), "--out", "-o", help="Root folder of run folders (never overwritten).")


def _load_commands() -> None:
    for name in COMMAND_MODULES:
        importlib.import_module(f"{__package__}.{name}")


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app; a known error becomes one line on stderr and exit code 1."""
    _load_commands()
    try:
        app(args=argv, prog_name="xpress-slam")
    except XpressSlamError as exc:
        err_console.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True)
        return 1
    except SystemExit as exc:
        return int(exc.code or 0) if not isinstance(exc.code, str) else 1
    except KeyboardInterrupt:
        err_console.print("[bold red]interrupted[/]")
        return 130
    return 0


def run() -> None:
    sys.exit(main())
