"""The typer app, logging set-up, and the one error handler of the CLI.

Command modules add themselves with ``@app.command()``; ``main()`` imports them all, runs the app,
and turns an ``XpressSlamError`` or an OS error (disk full, no permission) into one red line and exit
code 1 (no traceback), and Ctrl-C into one line and exit code 130. Long loops run inside
``graceful_interrupt()``: the first Ctrl-C asks them to stop after the current frame (they keep what
is done), a second one stops at once.
"""

from __future__ import annotations

import importlib
import inspect
import logging
import signal
import sys
import threading
from contextlib import contextmanager
from typing import Iterator

import typer
from rich.console import Console
from rich.logging import RichHandler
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
console = Console(emoji=False)
err_console = Console(stderr=True, emoji=False)
"""No emoji codes: rich would turn ``gt_pose.csv:100:`` into a picture and lose the line number."""


def plain(text: object) -> Text:
    """File names and user text for the console as they are: no markup, no emoji, no highlighting, and a
    newline or carriage return shown as ``\\n`` / ``\\r`` so that a message is one line (a value with a newline
    cannot print a fake ``WARNING`` line)."""
    return Text(str(text).replace("\r", "\\r").replace("\n", "\\n"))


def say(target: Console, label: str, text: object, style: str = "bold red") -> None:
    """One line: ``label`` in ``style``, then ``text`` as it is (``plain``)."""
    target.print(Text.assemble((label, style), " ", plain(text)), highlight=False, soft_wrap=True)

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
        return Text(rate + (f", {loops} loops" if loops is not None else ""), style="progress.data.speed")


PROGRESS_BAR_WIDTH = 12
"""Characters of the bar itself: narrow enough that the counts beside it fit on an 80-column terminal."""


@contextmanager
def progress_bar(description: str, total: int | None, unit: str = "frames/s") -> Iterator[callable]:
    """A rich progress bar with the rate so far; yields ``advance(n=1, **fields)`` (e.g. ``loops=3``)."""
    columns = [TextColumn("[bold blue]{task.description}"), BarColumn(bar_width=PROGRESS_BAR_WIDTH),
               MofNCompleteColumn(), RateColumn(unit), TimeElapsedColumn(), TimeRemainingColumn()]
    with Progress(*columns, console=err_console, transient=False) as progress:
        task = progress.add_task(description, total=total)
        yield lambda n=1, **fields: progress.update(task, advance=n, **fields)


STOP_SIGNALS = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM", signal.SIGHUP: "SIGHUP"}
"""The signals a long command stops on gracefully (a terminal's Ctrl-C, a batch scheduler's SIGTERM, a closed
terminal's SIGHUP); the exit code is then 128 + the signal's number (130, 143, 129)."""


class RunInterrupted(KeyboardInterrupt):
    """A signal ended a command after it kept what was done; the message says where it is."""

    def __init__(self, message: str = "", signum: int | None = None):
        super().__init__(message)
        self.signum = signum


class StopFlag:
    """``stop(i=None) -> bool`` of a frame loop: True once one of ``STOP_SIGNALS`` arrived (``signum``), so the
    loop ends after its current frame. While ``hold()`` is on (the run folder being written) a further signal
    waits for the end of the writing instead of stopping at once."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.holding = False

    def __call__(self, i: int | None = None) -> bool:
        return self.signum is not None

    @contextmanager
    def hold(self) -> Iterator[None]:
        self.holding = True
        try:
            yield
        finally:
            self.holding = False

    def interrupted(self, message: str) -> RunInterrupted:
        """The exception that ends the command after a stop (its exit code: 128 + the signal's number)."""
        return RunInterrupted(message, self.signum)

    def on_signal(self, signum: int, frame=None) -> None:
        name = STOP_SIGNALS.get(signum, f"signal {signum}")
        if self.holding:
            self.signum = self.signum or signum
            err_console.print(f"{name}: writing the results; stopping once they are written", highlight=False,
                              markup=False)
            return
        if self.signum is not None:
            raise RunInterrupted(f"{name} again: stopped at once, inside a frame", signum)
        self.signum = signum
        err_console.print(f"{name}: stopping after this frame and keeping what is done ({name} again to stop at "
                          "once)", style="bold yellow", highlight=False, markup=False)


@contextmanager
def graceful_interrupt(flag: StopFlag | None = None) -> Iterator[StopFlag]:
    """Yields ``flag`` (a new ``StopFlag`` if None), set by the first of ``STOP_SIGNALS`` (the loop then ends
    after its current frame); a second signal raises ``RunInterrupted`` at once, except while the flag holds.
    Outside the main thread (no signals there) the flag is never set."""
    flag = flag if flag is not None else StopFlag()
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return
    previous = {s: signal.signal(s, flag.on_signal) for s in STOP_SIGNALS}
    try:
        yield flag
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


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


def cli_monitor(stop: StopFlag | None = None):
    """The ``runs.Monitor`` of the CLI: rich progress bars, Ctrl-C / SIGTERM / SIGHUP as a stop request after
    the current frame (into ``stop``, whose signal the command's exit code then gives), the task progress
    bar that reports each failed task as it fails."""
    from ..runs import Monitor

    return Monitor(progress_bar, lambda: graceful_interrupt(stop), run_tasks)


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
                say(console, f"{outcome.task.describe()} skipped:", outcome.error)
                if outcome.traceback:
                    logging.getLogger(__name__).error("%s", outcome.traceback.rstrip())

        return executor.run(tasks, update)


def reflow(doc: str) -> str:
    """A command's docstring as help text: the lines of a paragraph joined, so that the terminal wraps them
    at its own width (typer keeps the docstring's line breaks); indented lines (examples) stay as they are."""
    paragraphs = inspect.cleandoc(doc).split("\n\n")
    return "\n\n".join(p if any(line.startswith(" ") for line in p.splitlines()) else " ".join(p.split())
                       for p in paragraphs)


def _load_commands() -> None:
    for name in COMMAND_MODULES:
        importlib.import_module(f"{__package__}.{name}")
    for command in app.registered_commands:
        if command.help is None and command.callback is not None and command.callback.__doc__:
            command.help = reflow(command.callback.__doc__)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app; a known error becomes one line on stderr and exit code 1."""
    _load_commands()
    try:
        app(args=argv, prog_name="xpress-slam")
    except XpressSlamError as exc:
        say(err_console, "error:", exc)
        return 1
    except OSError as exc:
        say(err_console, "error:", os_error_message(exc))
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
    """One line, and exit code 128 + the signal's number (130 for Ctrl-C)."""
    say(err_console, "interrupted" + (":" if str(exc) else ""), exc)
    return 128 + int(getattr(exc, "signum", None) or signal.SIGINT)


def run() -> None:
    sys.exit(main())
