"""Errors the package raises on purpose.

Every error a user can cause (bad files, bad config, bad arguments) is an ``XpressSlamError``;
the CLI turns it into one red line and exit code 1. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

from pathlib import Path


class XpressSlamError(Exception):
    """Base class of all errors caused by the user's input; names the file and, where known, the line."""

    def __init__(self, message: str, path: str | Path | None = None, line: int | None = None):
        self.path = Path(path) if path is not None else None
        self.line = line
        self.reason = message
        where = ""
        if self.path is not None:
            where = f"{self.path}:{line}: " if line is not None else f"{self.path}: "
        super().__init__(f"{where}{message}")


class ConfigError(XpressSlamError):
    """A configuration file or value is invalid."""


class DataError(XpressSlamError):
    """Input data is missing or malformed."""


class FrameReadError(DataError):
    """One radar frame could not be read (corrupt or missing image).

    Long runs catch this, skip the frame and count it; the frame keeps its timestamp slot so that
    frames never shift against their stamps.
    """
