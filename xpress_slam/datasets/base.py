"""Shared parts of the dataset readers: lazy image-folder sequences and strict CSV parsing."""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np

from ..errors import DataError, FrameReadError
from ..types import GpsTrack, RadarFrame, RadarSettings, Trajectory
from .config import DatasetConfig

log = logging.getLogger(__name__)


def read_image_u8(path: Path, inverted: bool = False) -> np.ndarray:
    """Read a single-channel radar PNG (8- or 16-bit) as uint8; raise FrameReadError if unreadable."""
    data = np.fromfile(path, dtype=np.uint8) if path.is_file() else None
    if data is None:
        raise FrameReadError("radar image not found", path)
    image = cv2.imdecode(data, cv2.IMREAD_ANYDEPTH | cv2.IMREAD_GRAYSCALE) if data.size else None
    if image is None:
        raise FrameReadError("radar image is corrupt or not an image", path)
    if image.ndim != 2:
        image = image[..., 0]
    if image.dtype == np.uint16:
        # 16-bit radar PNGs: scale the full 16-bit range to 8 bits unless the values already fit.
        image = (image // 257).astype(np.uint8) if image.max() > 255 else image.astype(np.uint8)
    elif image.dtype != np.uint8:
        image = np.clip(image, 0, 255).astype(np.uint8)
    if image.shape[0] != image.shape[1]:
        raise FrameReadError(f"radar image must be square, got {image.shape[1]}x{image.shape[0]} px", path)
    if inverted:
        image = 255 - image
    return image


def image_size_of(path: Path) -> int:
    """Side length in pixels of a square radar image."""
    return read_image_u8(path).shape[0]


def parse_rows(path: Path, n_cols: int | tuple[int, ...], delimiter: str | None = ",",
               allow_header: bool = True, comment: str = "#") -> list[tuple[int, list[str]]]:
    """Split a text table into rows of fields, with 1-based line numbers.

    Blank lines and comment lines are skipped; a first line that is not numeric is taken as a
    header when ``allow_header``. A row with the wrong number of fields raises DataError naming the
    file and the line.
    """
    if not path.is_file():
        raise DataError("file not found", path)
    allowed = (n_cols,) if isinstance(n_cols, int) else tuple(n_cols)
    rows: list[tuple[int, list[str]]] = []
    with path.open("r", encoding="utf-8", errors="replace") as fh:
        for lineno, raw in enumerate(fh, start=1):
            line = raw.strip()
            if not line or line.startswith(comment):
                continue
            fields = [f.strip() for f in (line.split(delimiter) if delimiter else line.split())]
            if not rows and allow_header and not _is_number(fields[0]):
                continue
            if len(fields) not in allowed:
                want = " or ".join(str(a) for a in allowed)
                raise DataError(f"expected {want} fields, found {len(fields)}", path, lineno)
            rows.append((lineno, fields))
    return rows


def to_float(value: str, path: Path, line: int, what: str) -> float:
    try:
        out = float(value)
    except ValueError:
        raise DataError(f"{what} is not a number: {value!r}", path, line) from None
    if not np.isfinite(out):
        raise DataError(f"{what} is not finite: {value!r}", path, line)
    return out


def to_int(value: str, path: Path, line: int, what: str) -> int:
    try:
        return int(value)
    except ValueError:
        raise DataError(f"{what} is not an integer: {value!r}", path, line) from None


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def check_sorted(stamps_ns: np.ndarray, path: Path, lines: list[int] | None = None, what: str = "timestamps",
                 strict: bool = False) -> np.ndarray:
    """Order to read rows in by time; warn (or raise, ``strict``) on unsorted or duplicate stamps."""
    stamps_ns = np.asarray(stamps_ns, np.int64)
    d = np.diff(stamps_ns)
    if np.any(d <= 0):
        bad = int(np.argmax(d <= 0)) + 1
        line = lines[bad] if lines is not None else None
        kind = "duplicate" if d[bad - 1] == 0 else "out of order"
        msg = f"{what} not strictly increasing ({kind} at row {bad + 1})"
        if strict:
            raise DataError(msg, path, line)
        where = f"{path}:{line}" if line is not None else str(path)
        log.warning("%s: %s; sorting by time and dropping duplicates", where, msg)
    order = np.argsort(stamps_ns, kind="stable")
    keep = np.ones(len(order), bool)
    keep[1:] = np.diff(stamps_ns[order]) != 0
    return order[keep]


class ImageFolderSequence:
    """A sequence of radar images on disk, read lazily; one timestamp per image.

    Subclasses (one per format) find the files, the stamps, the GPS and the settings; this class
    serves the frames. A frame that cannot be read raises FrameReadError for that index only.
    """

    format_name = "images"

    def __init__(self, name: str, image_paths: list[Path], stamps_ns: np.ndarray, settings: RadarSettings,
                 gps: GpsTrack | None = None, ground_truth: Trajectory | None = None,
                 geodetic_origin: tuple[float, float] | None = None, metadata: dict[str, Any] | None = None,
                 loader: Callable[[Path, bool], np.ndarray] = read_image_u8):
        if len(image_paths) != len(stamps_ns):
            raise ValueError("one stamp per image")
        self.name = name
        self.image_paths = list(image_paths)
        self.stamps_ns = np.asarray(stamps_ns, np.int64)
        self.settings = settings
        self.gps = gps
        self.ground_truth = ground_truth
        self.geodetic_origin = geodetic_origin
        self.metadata = dict(metadata or {})
        self._loader = loader

    def __len__(self) -> int:
        return len(self.image_paths)

    def __getitem__(self, index: int) -> RadarFrame:
        if not -len(self) <= index < len(self):
            raise IndexError(index)
        index = index % len(self)
        path = self.image_paths[index]
        image = self._loader(path, self.settings.inverted)
        if image.shape[0] != self.settings.image_size_px:
            raise FrameReadError(f"image is {image.shape[0]} px, the sequence's others are "
                                 f"{self.settings.image_size_px} px", path)
        return RadarFrame(int(self.stamps_ns[index]), image, self.settings, index)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, frames={len(self)})"


def apply_overrides(settings: RadarSettings, config: DatasetConfig | None) -> RadarSettings:
    """The reader's settings with the config's non-None radar fields on top."""
    if config is None:
        return settings
    changes = {k: getattr(config, k) for k in ("resolution_m", "max_range_m", "min_range_m", "inverted")
               if getattr(config, k) is not None}
    return replace(settings, **changes) if changes else settings
