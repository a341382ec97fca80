"""Run folders: ``<out>/<sequence>/<kind>/<YYYY-mm-dd_HH-MM-SS>/`` plus one ``latest`` link per kind.

``kind`` is the command that made the run (``run``, ``odometry``, ``pr-eval``, ``batch``), so that the
commands never move each other's ``latest``. A run folder is never overwritten, and it is safe:

* it is created and checked for writing before the computation starts (``RunFolder.create``), so a
  bad ``--out`` costs one line, not the result;
* the files of a run are written into a hidden staging folder (``RunFolder.staging``) and renamed into
  the run folder only when all of them are written (``RunFolder.commit``): a full disk leaves the
  run folder without half-written files;
* ``latest`` moves only after the commit.

OS errors (a full disk, no permission) become an ``OutputError`` naming the path.
"""

from __future__ import annotations

import errno
import os
import shutil
from contextlib import contextmanager
from datetime import datetime
from pathlib import Path
from typing import Iterator

from ..errors import XpressSlamError

RUN_KINDS = ("run", "odometry", "pr-eval", "batch", "sweep", "localize")
STAGING = ".partial"
CHECKPOINT_FILE = "checkpoint.pkl"


class OutputError(XpressSlamError):
    """An output folder or file cannot be written (not a folder, no permission, disk full)."""


def os_error_message(exc: OSError, path: str | Path | None = None) -> str:
    """``<path>: <what the OS said>`` for an OSError, e.g. ``results/x/metrics.json: No space left on device``."""
    where = exc.filename if exc.filename is not None else path
    reason = exc.strerror or str(exc)
    if exc.errno == errno.ENOSPC:
        reason = "no space left on device"
    elif exc.errno in (errno.EACCES, errno.EPERM):
        reason = "permission denied"
    elif exc.errno == errno.EROFS:
        reason = "read-only file system"
    return f"{where}: {reason}" if where is not None else reason


@contextmanager
def output_errors(path: str | Path | None = None) -> Iterator[None]:
    """Turn an OSError inside the block into an ``OutputError`` naming the path."""
    try:
        yield
    except OSError as exc:
        raise OutputError(os_error_message(exc, path)) from exc


def check_out_root(out_root: str | Path) -> Path:
    """The root of the run folders, created if missing; OutputError when it is a file, when its parent
    does not exist (a typo or an unmounted disk would otherwise create a tree in the wrong place) or
    when it cannot be written."""
    root = Path(out_root)
    if root.exists() and not root.is_dir():
        raise OutputError(f"{root}: --out is a file, not a folder")
    if not root.exists():
        parent = root.absolute().parent
        if not parent.is_dir():
            raise OutputError(f"{root}: its parent folder {parent} does not exist")
        with output_errors(root):
            root.mkdir()
    if not os.access(root, os.W_OK | os.X_OK):
        raise OutputError(f"{root}: permission denied (the folder is not writable)")
    return root


def write_atomically(path: str | Path, data: bytes | str) -> Path:
    """Write a file under a temporary name and rename it (a reader never sees half a file)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with output_errors(path):
        try:
            with open(tmp, "wb") as fh:
                fh.write(data.encode() if isinstance(data, str) else data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, path)
        finally:
            if tmp.exists():
                tmp.unlink()
    return path


def is_plain_name(name: str) -> bool:
    """Whether ``name`` is one plain folder name (no separator, not '.' or '..', not hidden): a sequence name
    that cannot put a run folder outside the output root."""
    return (isinstance(name, str) and bool(name) and not name.startswith(".") and "/" not in name
            and "\\" not in name and "\0" not in name and Path(name).name == name)


def _point_latest(base: Path, run: Path) -> None:
    latest = base / "latest"
    tmp = base / f".latest.{os.getpid()}"
    if tmp.is_symlink() or tmp.exists():
        tmp.unlink()
    tmp.symlink_to(run.name, target_is_directory=True)
    os.replace(tmp, latest)


class RunFolder:
    """One run folder being written: ``path`` the folder, ``staging`` where its files go until ``commit``."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    @classmethod
    def create(cls, out_root: str | Path, name: str, kind: str = "run") -> "RunFolder":
        """A fresh, writable run folder ``<out_root>/<name>/<kind>/<time>``; a second run in the same
        second gets a ``_1``, ``_2`` ... suffix. OutputError (one line naming the path) if it cannot be."""
        if kind not in RUN_KINDS:
            raise ValueError(f"unknown run kind {kind!r}")
        if name and not is_plain_name(name):  # ('': a sequence opened as '.', whose runs go under <out>/<kind>)
            raise OutputError(f"{name!r}: a sequence name must be a plain folder name (it names the run folders "
                              "under --out)")
        root = check_out_root(out_root)
        base = root / name / kind
        if base.exists() and not base.is_dir():
            raise OutputError(f"{base}: a file is in the way of the run folders")
        latest = base / "latest"
        if (latest.exists() or latest.is_symlink()) and not latest.is_symlink():
            raise OutputError(f"{latest}: a real {'folder' if latest.is_dir() else 'file'}, not the link to the newest "
                              "run that xpress_slam keeps there; rename or move it")
        with output_errors(base):
            base.mkdir(parents=True, exist_ok=True)
            stamp = datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
            for k in range(10_000):
                run = base / (stamp if k == 0 else f"{stamp}_{k}")
                try:
                    run.mkdir()
                    break
                except FileExistsError:
                    continue
            else:  # pragma: no cover - ten thousand runs in one second
                raise OutputError(f"{base}: cannot create a run folder")
        folder = cls(run)
        folder.check_writable()
        return folder

    @classmethod
    def reopen(cls, path: str | Path) -> "RunFolder":
        """An existing run folder (to write the rest of an interrupted run into)."""
        folder = cls(path)
        if not folder.path.is_dir():
            raise OutputError(f"{folder.path}: not a run folder")
        folder.check_writable()
        return folder

    @property
    def staging(self) -> Path:
        """The hidden folder the run's files are written into (created on first use)."""
        path = self.path / STAGING
        with output_errors(path):
            path.mkdir(exist_ok=True)
        return path

    @property
    def kind_folder(self) -> Path:
        return self.path.parent

    def check_writable(self) -> None:
        """Write and remove a probe file in the staging folder (OutputError naming the path if it fails)."""
        probe = self.staging / ".write-test"
        with output_errors(probe):
            probe.write_bytes(b"ok\n")
            probe.unlink()

    def commit(self, move_latest: bool = True) -> Path:
        """Rename every staged file into the run folder (replacing older ones), remove the staging
        folder, then point ``latest`` at the run folder. Returns the run folder."""
        staging = self.path / STAGING
        with output_errors(self.path):
            if staging.is_dir():
                for item in sorted(staging.iterdir()):
                    target = self.path / item.name
                    if target.is_dir() and not item.is_dir():
                        shutil.rmtree(target)
                    os.replace(item, target)
                staging.rmdir()
            if move_latest:
                _point_latest(self.kind_folder, self.path)
        return self.path

    def discard_staging(self) -> None:
        """Remove what was staged (after a failed write); the run folder keeps what it had."""
        shutil.rmtree(self.path / STAGING, ignore_errors=True)

    def abandon(self) -> None:
        """Remove a run folder that was never committed (the run failed before writing anything)."""
        self.discard_staging()
        try:
            self.path.rmdir()
        except OSError:  # something is in it: keep it
            pass

    def remove_file(self, name: str) -> None:
        with output_errors(self.path / name):
            (self.path / name).unlink(missing_ok=True)


def create_run_dir(out_root: str | Path, sequence_name: str, kind: str = "run") -> Path:
    """A fresh run folder with ``latest`` pointing at it at once (for writers that fill it directly)."""
    folder = RunFolder.create(out_root, sequence_name, kind)
    folder.discard_staging()
    return folder.commit()
