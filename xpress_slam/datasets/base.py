"""Shared parts of the dataset readers: image decoding, stamps, strict text tables, settings files.

Every reader converts its native images to THE image convention of ``types.py`` (heading-up, bow at
row 0, starboard to the right, uint8, echoes bright) on load, so nothing downstream knows formats.
"""

from __future__ import annotations

import hashlib
import logging
import re
import zlib
from dataclasses import replace
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any, Callable

import cv2
import numpy as np

from .. import config_base
from ..errors import DataError, FrameReadError
from ..types import (ROTATION_DIRECTIONS, STAMP_MOMENTS, GpsTrack, RadarFrame, RadarSettings, Trajectory,
                     frame_index)
from .config import DatasetConfig

log = logging.getLogger(__name__)

STAMP_FACTORS_NS = {"ns": 1, "us": 1_000, "ms": 1_000_000, "s": 1_000_000_000}


# ----------------------------------------------------------------------------------------------- images

def to_u8(image: np.ndarray) -> np.ndarray:
    """A decoded single-channel image as uint8: 16-bit scaled down unless its values already fit in 8."""
    if image.dtype == np.uint8:
        return image
    if image.dtype == np.uint16:
        return (image // 257).astype(np.uint8) if image.max() > 255 else image.astype(np.uint8)
    if np.issubdtype(image.dtype, np.floating):
        # float images: 0..1 (normalised) or 0..255
        scale = 255.0 if float(np.nanmax(image, initial=0.0)) <= 1.0 else 1.0
        return np.clip(np.nan_to_num(image) * scale, 0, 255).astype(np.uint8)
    return np.clip(image, 0, 255).astype(np.uint8)


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_defect(data: bytes) -> str | None:
    """What is wrong with a PNG's chunk structure (cut short, a chunk's CRC wrong, no IEND), or None.

    Checked before decoding so that a broken frame is told in one line by the reader, not by libpng
    (which prints its own ``libpng error`` line on stderr for every such frame)."""
    pos, n, view = len(PNG_SIGNATURE), len(data), memoryview(data)
    while pos + 12 <= n:
        length = int.from_bytes(data[pos:pos + 4], "big")
        end = pos + 12 + length
        if end > n:
            break
        kind = data[pos + 4:pos + 8]
        if zlib.crc32(view[pos + 4:end - 4]) != int.from_bytes(data[end - 4:end], "big"):
            return f"corrupt PNG (CRC error in its {kind.decode('latin-1')} chunk at byte {pos})"
        if kind == b"IEND":
            return None
        pos = end
    return f"truncated PNG ({n} bytes, no IEND chunk)"


def decode_image_u8(data: bytes | np.ndarray, where: Path | str) -> np.ndarray:
    """PNG/JPEG/... bytes -> square single-channel uint8 image; FrameReadError naming ``where`` if not."""
    buf = np.frombuffer(data, np.uint8) if isinstance(data, (bytes, bytearray, memoryview)) else np.asarray(data, np.uint8)
    if buf[:8].tobytes() == PNG_SIGNATURE:
        defect = png_defect(buf.tobytes())
        if defect is not None:
            raise FrameReadError(f"radar image is a {defect}", where)
    image = cv2.imdecode(buf, cv2.IMREAD_ANYDEPTH | cv2.IMREAD_ANYCOLOR) if buf.size else None
    if image is None:
        raise FrameReadError("radar image is corrupt or not an image", where)
    image = to_u8(grey(image, where))
    check_square(image, where)
    return image


_COLOUR_WARNED: set[str] = set()
"""Folders already warned about colour images (once per folder)."""


def grey(image: np.ndarray, where: Path | str) -> np.ndarray:
    """A decoded image as one channel: a grey image stored as colour loses nothing; a colour one (a screen
    capture with coloured echoes, an overlay) becomes its luminance, and the folder is warned about once."""
    if image.ndim == 2:
        return image
    colour = image[..., :3]
    if (colour == colour[..., :1]).all():
        return np.ascontiguousarray(colour[..., 0])
    folder = str(Path(where).parent)
    if folder not in _COLOUR_WARNED:
        _COLOUR_WARNED.add(folder)
        log.warning("%s: colour radar images (first %s); read as grey (luminance): the echo strength of a "
                    "coloured display may not map to brightness", folder, Path(where).name)
    return cv2.cvtColor(np.ascontiguousarray(colour), cv2.COLOR_BGR2GRAY)


def check_square(image: np.ndarray, where: Path | str) -> None:
    if image.shape[0] != image.shape[1]:
        raise FrameReadError(f"radar image must be square (a Cartesian scan centred on the ship), "
                             f"got {image.shape[1]}x{image.shape[0]} px", where)


def read_image_u8(path: Path) -> np.ndarray:
    """Read a single-channel radar PNG (8- or 16-bit) as uint8; raise FrameReadError if unreadable."""
    path = Path(path)
    if not path.is_file():
        raise FrameReadError("radar image not found", path)
    return decode_image_u8(np.fromfile(path, dtype=np.uint8), path)


def orient_image(image: np.ndarray, rotate_deg: int = 0, flip_lr: bool = False) -> np.ndarray:
    """Native image -> heading-up: rotate clockwise by ``rotate_deg`` (0/90/180/270), then mirror."""
    k = (int(rotate_deg) // 90) % 4
    if int(rotate_deg) % 90:
        raise ValueError("rotate_deg must be a multiple of 90")
    if k:
        image = np.rot90(image, -k)  # np.rot90 turns counter-clockwise for positive k
    if flip_lr:
        image = image[:, ::-1]
    return np.ascontiguousarray(image)


def frame_image(image: np.ndarray, settings: RadarSettings, where: Path | str, rotate_deg: int = 0,
                flip_lr: bool = False) -> np.ndarray:
    """A reader's native image as every stage takes it: heading-up (``orient_image``), echoes bright
    (``255 - image`` when ``settings.inverted``, ``dataset.inverted``), the sequence's size (else
    FrameReadError at ``where``). Every reader passes its frames through here, so polarity is set
    once, where frames enter, and no stage inverts on its own."""
    image = orient_image(image, rotate_deg, flip_lr)
    if image.shape[0] != settings.image_size_px:
        raise FrameReadError(f"image is {image.shape[0]} px, the sequence's others are "
                             f"{settings.image_size_px} px", where)
    return 255 - image if settings.inverted else image


def image_size_of(path: Path) -> int:
    """Side length in pixels of a square radar image."""
    return read_image_u8(path).shape[0]


def first_image_size(paths: list[Path], where: Path | str, tries: int = 20) -> int:
    """Side length of the first readable image among ``paths`` (a corrupt first frame is skipped)."""
    for path in paths[:tries]:
        try:
            return image_size_of(path)
        except FrameReadError as exc:
            log.warning("%s (looking for the image size)", exc)
    raise DataError(f"none of the first {min(tries, len(paths))} radar images can be read", where)


# ----------------------------------------------------------------------------------------------- tables

def parse_rows(path: Path, n_cols: int | tuple[int, ...], delimiter: str | None = ",",
               allow_header: bool = True, comment: str = "#") -> list[tuple[int, list[str]]]:
    """Split a text table into rows of fields, with 1-based line numbers.

    Blank lines and comment lines are skipped; a first line that is not numeric is taken as a
    header when ``allow_header``. A row with the wrong number of fields raises DataError naming the
    file and the line. ``delimiter=None`` splits on any whitespace.
    """
    path = Path(path)
    if not path.is_file():
        raise DataError("file not found", path)
    allowed = (n_cols,) if isinstance(n_cols, int) else tuple(n_cols)
    rows: list[tuple[int, list[str]]] = []
    first = True
    for lineno, raw in enumerate(config_base.read_text(path, DataError).splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith(comment):
            continue
        fields = [f.strip() for f in (line.split(delimiter) if delimiter else line.split())]
        if first and allow_header and not is_number(fields[0]):
            first = False  # only the first line can be a header
            continue
        first = False
        if len(fields) not in allowed:
            want = " or ".join(str(a) for a in allowed)
            raise DataError(f"expected {want} fields, found {len(fields)}{_separator_hint(line, delimiter)}",
                            path, lineno)
        rows.append((lineno, fields))
    return rows


def _separator_hint(line: str, delimiter: str | None) -> str:
    """Why a row may have split wrongly: fields separated by ';' or tabs (and decimal commas) instead of ','."""
    if delimiter != ",":
        return ""
    for other, name in ((";", "';'"), ("\t", "tabs")):
        if other in line:
            return (f" (the fields look separated by {name}: write ',' between fields and '.' for decimals, "
                    "not a decimal comma)")
    return ""


def read_header_table(path: Path, delimiter: str = ",") -> tuple[list[str], list[tuple[int, list[str]]]]:
    """A CSV whose first non-comment line is a header of column names: (names, rows with line numbers)."""
    path = Path(path)
    if not path.is_file():
        raise DataError("file not found", path)
    header: list[str] | None = None
    rows: list[tuple[int, list[str]]] = []
    for lineno, raw in enumerate(config_base.read_text(path, DataError).splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = [f.strip() for f in line.split(delimiter)]
        if header is None:
            if is_number(fields[0]):
                raise DataError("the first line must be a header naming the columns", path, lineno)
            header = [f.lower() for f in fields]
            continue
        if len(fields) != len(header):
            raise DataError(f"expected {len(header)} fields (as in the header), found {len(fields)}"
                            f"{_separator_hint(line, delimiter)}", path, lineno)
        rows.append((lineno, fields))
    if header is None:
        raise DataError("empty file (expected a header line)", path)
    return header, rows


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


def is_number(text: str) -> bool:
    """Whether ``text`` parses as a float (a stamp, a CSV field that is not a header)."""
    try:
        float(text)
    except ValueError:
        return False
    return True


# ----------------------------------------------------------------------------------------------- stamps

def infer_stamp_unit(values: np.ndarray) -> str:
    """Guess the unit of Unix timestamps from their magnitude (ns ~1e18, us ~1e15, ms ~1e12, s ~1e9).

    Stamps below 1e8 (relative times) are taken as seconds.
    """
    top = float(np.max(np.abs(values))) if len(values) else 0.0
    for unit, low in (("ns", 1e17), ("us", 1e14), ("ms", 1e11)):
        if top >= low:
            return unit
    return "s"


UNIT_NAMES = {"ns": "nanoseconds", "us": "microseconds", "ms": "milliseconds", "s": "seconds"}


def warn_unless_ns(stamps_ns: np.ndarray, where: Path | str, what: str) -> None:
    """Warn when stamps that should be Unix nanoseconds are of another magnitude, naming the unit they
    look like (``infer_stamp_unit``) or a counter."""
    if not len(stamps_ns):
        return
    unit = infer_stamp_unit(np.asarray(stamps_ns, float))
    if unit == "ns":
        return
    top = int(np.max(stamps_ns))
    looks = UNIT_NAMES[unit] if top >= 10**8 else "a counter or relative seconds"
    log.warning("%s: %s look like %s, not Unix nanoseconds (largest %d)", where, what, looks, top)


DECIMAL_STAMP = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)
"""A timestamp as text: ASCII digits, a point, an exponent; no '_' separators, other scripts' digits or
spaces inside, which Python's number parsers would accept."""


def stamp_to_ns(text: str, unit: str, path: Path | str, line: int | None, what: str = "timestamp") -> int:
    """A decimal timestamp string in ``unit`` -> integer nanoseconds, exactly (no float rounding)."""
    if not DECIMAL_STAMP.fullmatch(text.strip()):
        raise DataError(f"{what} is not a number: {text!r}", path, line)
    try:
        value = Decimal(text.strip())
    except InvalidOperation:
        raise DataError(f"{what} is not a number: {text!r}", path, line) from None
    if not value.is_finite():
        raise DataError(f"{what} is not finite: {text!r}", path, line)
    return int(value * STAMP_FACTORS_NS[unit])


def stamps_to_ns(texts: list[str], unit: str, path: Path | str, lines: list[int] | None = None,
                 what: str = "timestamp") -> tuple[np.ndarray, str]:
    """Many timestamp strings -> (int64 ns, unit used); ``unit='auto'`` infers it from the magnitude."""
    if unit == "auto":
        approx = np.array([_approx(t, path, lines[i] if lines else None, what) for i, t in enumerate(texts)])
        unit = infer_stamp_unit(approx)
        log.debug("%s: %s read as %s", path, what, unit)
    out = np.array([stamp_to_ns(t, unit, path, lines[i] if lines else None, what) for i, t in enumerate(texts)],
                   np.int64)
    return out, unit


def _approx(text: str, path: Path | str, line: int | None, what: str) -> float:
    if not DECIMAL_STAMP.fullmatch(text.strip()):
        raise DataError(f"{what} is not a number: {text!r}", path, line)
    return float(text)


def drop_repeated_images(files: list[Path], stamps_ns: np.ndarray, what: str = "file name") -> tuple[list[Path],
                                                                                                   np.ndarray]:
    """Images (sorted by stamp) that another image's name gives the same stamp: when both hold the same bytes,
    the first is kept and the pair named in a warning; when they differ, which is the frame cannot be told,
    so a DataError names both."""
    stamps_ns = np.asarray(stamps_ns, np.int64)
    keep = np.ones(len(files), bool)
    for k in np.flatnonzero(np.diff(stamps_ns) == 0) + 1:
        first = files[int(np.flatnonzero(stamps_ns == stamps_ns[k])[0])]
        if first.read_bytes() != files[k].read_bytes():
            raise DataError(f"{first.name} and {files[k].name} have the same {what} stamp {stamps_ns[k]} but "
                            "different images; remove the wrong one", files[k].parent)
        log.warning("%s: %s has the same %s stamp as %s and the same image; %s is used", files[k].parent,
                    files[k].name, what, first.name, first.name)
        keep[k] = False
    return [f for f, k in zip(files, keep) if k], stamps_ns[keep]


def check_sorted(stamps_ns: np.ndarray, path: Path, lines: list[int] | None = None, what: str = "timestamps",
                 strict: bool = False) -> np.ndarray:
    """Order to read rows in by time; warn (or raise, ``strict``) on unsorted or duplicate stamps.

    Returns the indices that sort the rows by time, with later duplicates of a stamp dropped.
    """
    stamps_ns = np.asarray(stamps_ns, np.int64)
    d = np.diff(stamps_ns)
    if np.any(d <= 0):
        bad = int(np.argmax(d <= 0)) + 1
        line = lines[bad] if lines is not None else None
        kind = "duplicate" if d[bad - 1] == 0 else "out of order"
        n_dup = int(len(stamps_ns) - len(np.unique(stamps_ns)))
        at = "" if line is not None else f" at row {bad + 1}"
        msg = f"{what} not strictly increasing (first {kind}{at}; {n_dup} duplicate stamps in all)"
        if strict:
            raise DataError(msg, path, line)
        where = f"{path}:{line}" if line is not None else str(path)
        log.warning("%s: %s; sorting by time and dropping duplicates", where, msg)
    order = np.argsort(stamps_ns, kind="stable")
    keep = np.ones(len(order), bool)
    keep[1:] = np.diff(stamps_ns[order]) != 0
    return order[keep]


def match_stamps(listed_ns: np.ndarray, named_ns: np.ndarray, tolerance_ns: int) -> np.ndarray:
    """For each listed stamp, the index of the nearest named stamp (e.g. an image file name) within
    ``tolerance_ns``, or -1; each named stamp is matched at most once. Both inputs sorted ascending.

    Recordings whose stamp list and file names come from different clocks or roundings differ by
    milliseconds; matched exactly, every frame would count twice, once listed without an image and
    once as an image not listed.
    """
    listed_ns, named_ns = np.asarray(listed_ns, np.int64), np.asarray(named_ns, np.int64)
    out = np.full(len(listed_ns), -1, np.int64)
    if not len(named_ns):
        return out
    right = np.clip(np.searchsorted(named_ns, listed_ns), 0, len(named_ns) - 1)
    left = np.clip(right - 1, 0, len(named_ns) - 1)
    d_left, d_right = np.abs(listed_ns - named_ns[left]), np.abs(named_ns[right] - listed_ns)
    nearest = np.where(d_left <= d_right, left, right)
    offset = np.minimum(d_left, d_right)
    used = np.zeros(len(named_ns), bool)
    for k in np.argsort(offset, kind="stable"):  # closest pairs first, one-to-one
        if offset[k] <= tolerance_ns and not used[nearest[k]]:
            out[k] = nearest[k]
            used[nearest[k]] = True
    return out


def check_gps_overlap(frame_stamps_ns: np.ndarray, gps: GpsTrack | None, path: Path | str) -> None:
    """Warn when the GPS fixes do not overlap the frames in time: a wrong unit or clock, most likely."""
    if gps is None or len(gps) == 0 or len(frame_stamps_ns) == 0:
        return
    f0, f1 = int(frame_stamps_ns[0]), int(frame_stamps_ns[-1])
    g0, g1 = int(gps.stamps_ns[0]), int(gps.stamps_ns[-1])
    if g1 < f0 or g0 > f1:
        log.warning("%s: the GPS fixes (%.3f..%.3f s) do not overlap the radar frames (%.3f..%.3f s); "
                    "are both in Unix time with the right unit?", path, g0 * 1e-9, g1 * 1e-9, f0 * 1e-9, f1 * 1e-9)


def sorted_gps(stamps_ns: np.ndarray, lat: np.ndarray, lon: np.ndarray, alt: np.ndarray | None,
               cov: np.ndarray | None, path: Path | str, lines: list[int] | None) -> GpsTrack:
    """A GpsTrack with its rows sorted by time (warning on unsorted/duplicate rows)."""
    order = check_sorted(stamps_ns, Path(path), lines, "GPS stamps")
    return GpsTrack(np.asarray(stamps_ns)[order], np.asarray(lat)[order], np.asarray(lon)[order],
                    None if alt is None else np.asarray(alt)[order], None if cov is None else np.asarray(cov)[order],
                    str(path), None if lines is None else np.asarray(lines, np.int64)[order])


def check_lat_lon(lat: float, lon: float, path: Path | str, line: int | None) -> None:
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise DataError(f"lat/lon out of range: {lat}, {lon} (columns swapped, or not in degrees?)", path, line)


def geodetic_origin(value: Any, path: Path | str) -> tuple[float, float] | None:
    """A side file's ``geodetic_origin: [lat, lon]`` as two floats in range (None when not given); DataError
    naming the file otherwise."""
    if value is None:
        return None
    if not (isinstance(value, (list, tuple)) and len(value) == 2):
        raise DataError(f"geodetic_origin must be [lat, lon] in degrees, got {value!r}", path)
    if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in value):
        raise DataError(f"geodetic_origin must be [lat, lon] in degrees (two numbers), got {list(value)!r}", path)
    lat, lon = float(value[0]), float(value[1])
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise DataError(f"geodetic_origin {list(value)!r} is out of range: latitude within +-90, longitude "
                        "within +-180 (swapped?)", path)
    return lat, lon


# ----------------------------------------------------------------------------------------------- settings

def read_yaml_mapping(path: Path) -> dict[str, Any]:
    """A YAML file whose top level is a mapping (DataError naming the file and line otherwise)."""
    return config_base.read_yaml_mapping(path, DataError, "a mapping of names to values").data


RADAR_NUMBERS = ("resolution_m", "max_range_m", "min_range_m", "rotation_rpm", "pulse_length_m")
"""The numeric ``RadarSettings`` fields a side file may set."""
MAX_RADAR_RANGE_M = 200_000.0
"""No marine radar sees beyond ~100 nautical miles (185 km): a distance setting above this is a typo or a wrong
unit (and would overflow the polar grids)."""
MAX_ROTATION_RPM = 600.0
"""Marine antennas turn at 12-60 rpm (some 120-250); above this the setting is not an antenna speed."""
RADAR_CHOICES = {"rotation_direction": ROTATION_DIRECTIONS, "stamp_moment": tuple(STAMP_MOMENTS)}
"""The ``RadarSettings`` fields a side file may set to one of a few names (the antenna's turn)."""


def check_radar_numbers(settings: dict[str, Any], where: Path | str) -> dict[str, Any]:
    """The side-file radar settings with the numeric ones as floats; DataError naming ``where`` if
    one is not a number or is negative (or a zero resolution or antenna speed), or a turn setting is not
    one of its names."""
    out = dict(settings)
    for key in RADAR_NUMBERS:
        if out.get(key) is None:
            continue
        try:
            out[key] = float(out[key])
        except (TypeError, ValueError):
            raise DataError(f"{key} must be a number, got {out[key]!r}", where) from None
        if out[key] < 0 or (key in ("resolution_m", "rotation_rpm") and out[key] == 0):
            raise DataError(f"{key} must be positive, got {out[key]}", where)
        limit = MAX_ROTATION_RPM if key == "rotation_rpm" else MAX_RADAR_RANGE_M
        if not out[key] <= limit:  # (NaN too)
            raise DataError(f"{key} {out[key]:g} is beyond any marine radar's (at most {limit:g}); a typo or a wrong "
                            "unit?", where)
    for key, allowed in RADAR_CHOICES.items():
        if out.get(key) is not None and out[key] not in allowed:
            raise DataError(f"{key} must be one of {', '.join(allowed)}, got {out[key]!r}", where)
    for key in ("inverted", "intra_scan_motion"):
        if key in out and out[key] is not None:
            out[key] = bool(out[key])
    return out


RADAR_OVERRIDES = ("resolution_m", "max_range_m", "min_range_m", "inverted", "pulse_length_m", "rotation_rpm",
                   *RADAR_CHOICES, "intra_scan_motion")
"""The ``dataset`` config fields that override a reader's ``RadarSettings``."""


def apply_overrides(settings: RadarSettings, config: DatasetConfig | None) -> RadarSettings:
    """The reader's settings with the config's non-None radar fields on top."""
    if config is None:
        return settings
    changes = {k: getattr(config, k) for k in RADAR_OVERRIDES if getattr(config, k) is not None}
    return replace(settings, **changes) if changes else settings


def check_ranges(settings: RadarSettings, where: Path | str, config: DatasetConfig | None = None,
                 from_file: bool = False) -> None:
    """DataError when a blind zone that the user set (in the config's ``dataset`` section, or in the
    data's settings file: ``from_file``) reaches the maximum range, so no echo would be left; naming
    where the numbers came from. A format's default blind zone on a small image is left alone."""
    if settings.min_range_m < settings.max_range_m:
        return
    set_by = [f"dataset.{k}" for k in ("min_range_m", "max_range_m") if config is not None and getattr(config, k)]
    if not set_by and not from_file:
        return
    source = f" (set by {' and '.join(set_by)} in the config)" if set_by else ""
    raise DataError(f"min_range_m {settings.min_range_m:g} m is not below max_range_m {settings.max_range_m:g} m"
                    f"{source}", where)


def orientation_from(config: DatasetConfig | None, default_rotate_deg: int = 0,
                     default_flip_lr: bool = False) -> tuple[int, bool]:
    """(rotate_deg, flip_lr): the config's values where set, else the format's (or data file's) default."""
    rotate = default_rotate_deg if config is None or config.rotate_deg is None else config.rotate_deg
    flip = default_flip_lr if config is None or config.flip_lr is None else config.flip_lr
    if int(rotate) % 90:
        raise DataError(f"rotate_deg must be 0, 90, 180 or 270, got {rotate}")
    return int(rotate) % 360, bool(flip)


def limit_frames(config: DatasetConfig | None, n: int) -> int:
    return n if config is None or config.max_frames is None else min(n, config.max_frames)


# ----------------------------------------------------------------------------------------------- sequence

def warn_frame_gaps(stamps_ns: np.ndarray, paths: list[Path]) -> None:
    """Warn once when the frames' stamps have gaps (``info.frame_gaps``): turns missing that no stamp list
    keeps a slot for, which the odometry bridges by constant velocity."""
    from .info import FRAME_GAP_FACTOR, frame_gaps

    gaps = frame_gaps(stamps_ns)
    if not len(gaps):
        return
    dt = np.diff(np.asarray(stamps_ns, np.int64)) * 1e-9
    k = int(gaps[np.argmax(dt[gaps])])
    log.warning("%s: %d gaps in the frame stamps (over %g median intervals of %.2f s); the largest, %.1f s, between "
                "%s and %s (frames %d and %d); the odometry bridges a gap by constant velocity", paths[k].parent,
                len(gaps), FRAME_GAP_FACTOR, float(np.median(dt)), float(dt[k]), paths[k].name, paths[k + 1].name,
                k, k + 1)


class ImageFolderSequence:
    """A sequence of radar images on disk, read lazily; one timestamp per image.

    Subclasses (one per format) find the files, the stamps, the GPS and the settings; this class
    serves the frames. A frame that cannot be read raises FrameReadError for that index only, and a
    listed frame whose file is missing keeps its slot (it raises too), so frames never shift.
    """

    format_name = "images"

    def __init__(self, name: str, image_paths: list[Path], stamps_ns: np.ndarray, settings: RadarSettings,
                 gps: GpsTrack | None = None, ground_truth: Trajectory | None = None,
                 geodetic_origin: tuple[float, float] | None = None, metadata: dict[str, Any] | None = None,
                 loader: Callable[[Path], np.ndarray] = read_image_u8, rotate_deg: int = 0,
                 flip_lr: bool = False):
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
        self.rotate_deg = int(rotate_deg)
        self.flip_lr = bool(flip_lr)
        if self.rotate_deg or self.flip_lr:
            self.metadata.setdefault("orientation", {"rotate_deg": self.rotate_deg, "flip_lr": self.flip_lr})
        self._loader = loader
        self._digests: dict[int, bytes] = {}
        self._repeat_warned = False
        warn_frame_gaps(self.stamps_ns, self.image_paths)

    def __len__(self) -> int:
        return len(self.image_paths)

    def __getitem__(self, index: int) -> RadarFrame:
        index = frame_index(index, len(self))
        path = self.image_paths[index]
        image = frame_image(self._loader(path), self.settings, path, self.rotate_deg, self.flip_lr)
        self._check_repeat(index, image, path)
        return RadarFrame(int(self.stamps_ns[index]), image, self.settings, index)

    def _check_repeat(self, index: int, image: np.ndarray, path: Path) -> None:
        """Warn once when a frame is the same image as the one before: a frozen radar picture, on which
        the odometry cannot but stand still."""
        digest = hashlib.blake2b(np.ascontiguousarray(image[::4, ::4]).data, digest_size=16).digest()
        self._digests[index] = digest
        if not self._repeat_warned and self._digests.get(index - 1) == digest and image.any():
            self._repeat_warned = True
            log.warning("%s: frame %d is the same image as frame %d (a frozen radar picture?); the odometry stands "
                        "still on repeated frames", path, index, index - 1)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, frames={len(self)})"
