"""The typer app, logging set-up, and the one error handler of the CLI.

Command modules add themselves with ``@app.command()``; ``main()`` imports them all, runs the app,
and turns an ``XpressSlamError`` or an OS error (disk full, no permission) into one red line and exit
code 1 (no traceback), and Ctrl-C into one line and exit code 130. Long loops run inside
``graceful_interrupt()``: the first Ctrl-C asks them to stop after the current frame (they keep what
is done), a second one stops at once.
"""

from __future__ import annotations

import importlib
import logging
import signal
import sys
import threading
from contextlib import contextmanager
from typing import Iterator

import typer
from rich.console import Console
from rich.logging import RichHandler
from rich.markup import escape
from rich.progress import (BarColumn, MofNCompleteColumn, Progress, ProgressColumn, Task, TextColumn,
                           TimeElapsedColumn, TimeRemainingColumn)
from rich.text import Text

from ..errors import XpressSlamError
from ..io.run_folder import os_error_message

app = typer.Typer(
    name="xpress-slam",
    help="Radar-only SLAM for ships: X-band radar odometry, XPRESS place recognition, loop closure.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
console = Console()
err_console = Console(stderr=True)

COMMAND_MODULES = ("config_cmd", "simulate", "odometry", "pr_eval", "info", "slam", "sweep", "multisession")


THIRD_PARTY_LOGGERS = ("matplotlib", "PIL", "rasterio", "fiona", "numexpr", "asyncio")
"""Libraries whose messages (matplotlib's font cache, ...) stay off the console unless --verbose."""


def setup_logging(verbose: bool = False) -> None:
    root = logging.getLogger()
    for h in list(root.handlers):
        root.removeHandler(h)
    handler = RichHandler(console=err_console, show_time=False, show_path=False, markup=False)
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO, format="%(message)s", handlers=[handler])
    for name in THIRD_PARTY_LOGGERS:
        logging.getLogger(name).setLevel(logging.DEBUG if verbose else logging.ERROR)


def _print_version(value: bool) -> None:
    if value:
        from .. import __version__

        console.print(f"xpress-slam {__version__}", highlight=False)
        raise typer.Exit()


@app.callback()
def _root(verbose: bool = typer.Option(False, "--verbose", "-v", help="Debug logging."),
          version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    setup_logging(verbose)


class RateColumn(ProgressColumn):
    """Items per second over the run so far (frames/s), and any ``loops`` field of the task."""

    def __init__(self, unit: str = "frames/s"):
        super().__init__()
        self.unit = unit

    def render(self, task: Task) -> Text:
        elapsed = task.elapsed or 0.0
        rate = f"{task.completed / elapsed:5.1f} {self.unit}" if elapsed > 0 and task.completed else f"  -   {self.unit}"
        loops = task.fields.get("loops")
        return Text(rate + (f"  {loops} loops" if loops is not None else ""), style="progress.data.speed")


@contextmanager
def progress_bar(description: str, total: int | None, unit: str = "frames/s") -> Iterator[callable]:
    """A rich progress bar with the rate so far; yields ``advance(n=1, **fields)`` (e.g. ``loops=3``)."""
    columns = [TextColumn("[bold blue]{task.description}"), BarColumn(), MofNCompleteColumn(), RateColumn(unit),
               TimeElapsedColumn(), TimeRemainingColumn()]
    with Progress(*columns, console=err_console, transient=False) as progress:
        task = progress.add_task(description, total=total)
        yield lambda n=1, **fields: progress.update(task, advance=n, **fields)


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C ended a command after it kept what was done; the message says where it is."""


@contextmanager
def graceful_interrupt() -> Iterator[callable]:
    """Yields ``stop(i=None) -> bool``: False until the first Ctrl-C, True after it (the loop then ends
    after its current frame); the second Ctrl-C raises KeyboardInterrupt at once. Outside the main
    thread (no signals there) ``stop`` is always False."""
    requested = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield lambda i=None: False
        return

    def handler(signum, frame):
        if requested.is_set():
            raise KeyboardInterrupt
        requested.set()
        err_console.print("[bold yellow]Ctrl-C: stopping after this frame and keeping what is done "
                          "(Ctrl-C again to stop at once)[/]", highlight=False)

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield lambda i=None: requested.is_set()
    finally:
        signal.signal(signal.SIGINT, previous)


def _interrupt_in(exc: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt behind an exception (typer turns one into ``Exit(130)``), if any."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def frame_overrides(frames: int | None, jump: int) -> dict | None:
    """The config override that makes the reader read far enough for ``--jump`` + ``--frames``."""
    return {"dataset": {"max_frames": jump + frames}} if frames else None


def cli_monitor():
    """The ``runs.Monitor`` of the CLI: rich progress bars, Ctrl-C as a stop request after the current
    frame, the task progress bar that reports each failed task as it fails."""
    from ..runs import Monitor

    return Monitor(progress_bar, graceful_interrupt, run_tasks)


def run_tasks(executor, tasks: list, description: str) -> list:
    """``executor.run(tasks)`` under a progress bar of tasks done / running / failed; a failed task is
    reported on the console as it fails (with its labels: sequence, setting)."""
    from rich.progress import TextColumn as Text

    columns = [TextColumn("[bold blue]{task.description}"), BarColumn(), MofNCompleteColumn(),
               Text("{task.fields[state]}"), TimeElapsedColumn(), TimeRemainingColumn()]
    with Progress(*columns, console=err_console, transient=False) as progress:
        bar = progress.add_task(f"{description} ({executor.describe()})", total=len(tasks), state="")

        def update(done: int, running: int, failed: int, outcome) -> None:
            progress.update(bar, completed=done, state=f"running {running}, failed {failed}")
            if outcome is not None and not outcome.ok:
                console.print(f"[bold red]{escape(outcome.task.describe())} skipped:[/] {escape(outcome.error)}",
                              highlight=False)
                if outcome.traceback:
                    logging.getLogger(__name__).error("%s", outcome.traceback.rstrip())

        return executor.run(tasks, update)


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
    except OSError as exc:
        err_console.print(f"[bold red]error:[/] {escape(os_error_message(exc))}", highlight=False, soft_wrap=True)
        return 1
    except SystemExit as exc:
        interrupt = _interrupt_in(exc)
        if interrupt is not None:
            return _report_interrupt(interrupt)
        return int(exc.code or 0) if not isinstance(exc.code, str) else 1
    except KeyboardInterrupt as exc:
        return _report_interrupt(exc)
    return 0


def _report_interrupt(exc: KeyboardInterrupt) -> int:
    detail = f": {exc}" if str(exc) else ""
    err_console.print(f"[bold red]interrupted[/]{escape(detail)}", highlight=False, soft_wrap=True)
    return 130


def run() -> None:
    sys.exit(main())
