"""What every run shares: the ``Monitor`` (progress display, Ctrl-C, task runner), opening a window of
a sequence, and reading a config given as a file or an object.

A run takes a ``Monitor``: ``progress(description, total, unit)`` is a context manager yielding
``advance(n=1, **fields)``; ``interrupt()`` is a context manager yielding ``stop(i=None) -> bool``
(True once the run should end after its current frame); ``run_tasks(executor, tasks, description)``
runs parallel tasks and returns their outcomes. ``QUIET`` shows nothing and never stops early.
"""

from __future__ import annotations

from contextlib import AbstractContextManager, contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator

from ..config import XpressSlamConfig, load_config
from ..datasets.config import DatasetConfig
from ..executor import Executor, Task, TaskOutcome
from ..types import Sequence

ConfigLike = XpressSlamConfig | str | Path | None
"""A config object, the path of a YAML file overriding the defaults, or None (the defaults)."""

Advance = Callable[..., None]
"""``advance(n=1, **fields)``: n more items done (fields such as ``loops=3`` for the display)."""

Stop = Callable[..., bool]
"""``stop(i=None) -> bool``: True once the loop should end after frame ``i``."""


@contextmanager
def no_progress(description: str, total: int | None, unit: str = "frames/s") -> Iterator[Advance]:
    yield lambda n=1, **fields: None


@contextmanager
def no_interrupt() -> Iterator[Stop]:
    yield lambda i=None: False


def plain_tasks(executor: Executor, tasks: list[Task], description: str) -> list[TaskOutcome]:
    return executor.run(tasks)


@dataclass(frozen=True)
class Monitor:
    """The progress display, the stop request and the task runner of a run (see the module docstring)."""

    progress: Callable[..., AbstractContextManager[Advance]] = no_progress
    interrupt: Callable[[], AbstractContextManager[Stop]] = no_interrupt
    run_tasks: Callable[[Executor, list[Task], str], list[TaskOutcome]] = plain_tasks


QUIET = Monitor()
"""No display, no early stop, tasks run as the executor runs them."""


def held(stop: Stop) -> AbstractContextManager[None]:
    """While a run folder is written: a stop request that can wait (one with ``hold()``, as the CLI's signal
    flag) waits for the writing to end instead of stopping it half-way."""
    hold = getattr(stop, "hold", None)
    return hold() if hold is not None else nullcontext()


def as_config(config: ConfigLike) -> XpressSlamConfig:
    """``config`` itself, or ``load_config`` of the YAML file it names (None: the defaults)."""
    return config if isinstance(config, XpressSlamConfig) else load_config(config)


def open_window(path: str | Path, dataset_config: DatasetConfig, format: str | None = None,
                jump: int = 0) -> Sequence:
    """Open a sequence and start it at frame ``jump`` (the reader already stops at ``dataset.max_frames``)."""
    from ..datasets.registry import open_sequence
    from ..datasets.window import frame_window

    return frame_window(open_sequence(Path(path), dataset_config, format), jump)
