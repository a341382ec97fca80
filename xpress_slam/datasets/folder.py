"""Plain folder for users' own radars: timestamped images, an optional GPS CSV, a small YAML.

::

    <folder>/radar.yaml          radar settings (resolution_m required, see below)
    <folder>/images/<stamp>.png  one square heading-up Cartesian image per antenna turn; the file name
                                 is its Unix time (ns, us, ms or s, detected from the magnitude or set
                                 by stamp_unit); images directly in <folder> work too
    <folder>/timestamps.csv      optional, instead of stamps in the names: header "file,stamp_ns" (or
                                 stamp_us / stamp_ms / stamp_s), one row per image
    <folder>/gps.csv             optional: header "stamp_ns,lat_deg,lon_deg[,alt_m]" (or stamp_s, ...)

``radar.yaml`` keys (the file may be left out when the config sets ``dataset.resolution_m``):
``resolution_m`` (required unless ``dataset.resolution_m`` is set),
``max_range_m`` (default: half the image width), ``min_range_m`` (default 75), the antenna's turn
(``rotation_rpm``, default 24; ``rotation_direction``: clockwise / counterclockwise, default
clockwise; ``stamp_moment``: which moment of the turn an image's stamp names, start / middle / end,
default middle), ``inverted`` (echoes dark), ``rotate_deg`` / ``flip_lr`` (turn the images heading-up, starboard
right), ``stamp_unit``, ``geodetic_origin: [lat, lon]``, and for bags ``radar_topic`` / ``gps_topic``.
The config's ``dataset`` section overrides every one of them.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DataError
from ..io.run_folder import is_plain_name
from ..types import TIMING_FIELDS, TIMING_STATED, GpsTrack, RadarSettings
from .base import (DECIMAL_STAMP, RADAR_CHOICES, RADAR_NUMBERS, RADAR_OVERRIDES, STAMP_FACTORS_NS,
                   ImageFolderSequence, check_gps_overlap, check_lat_lon, check_radar_numbers, check_ranges,
                   check_sorted, drop_repeated_images, first_image_size, geodetic_origin, is_number, limit_frames,
                   orientation_from, read_header_table, read_yaml_mapping, sorted_gps, stamp_to_ns, stamps_to_ns,
                   to_float)
from .config import DatasetConfig

log = logging.getLogger(__name__)

SIDE_FILE = "radar.yaml"
IMAGES_DIR = "images"
STAMPS_FILE = "timestamps.csv"
GPS_FILE = "gps.csv"
IMAGE_SUFFIXES = (".png", ".tif", ".tiff")

_SETTING_KEYS = {*RADAR_NUMBERS, *RADAR_CHOICES, "inverted", "intra_scan_motion"}
_OPTION_KEYS = {"rotate_deg", "flip_lr", "stamp_unit", "geodetic_origin", "radar_topic", "gps_topic", "name"}


def is_folder(path: Path) -> bool:
    """radar.yaml or timestamps.csv beside the images, or an images/ folder of time-stamped images."""
    path = Path(path)
    if not path.is_dir():
        return False
    if (path / SIDE_FILE).is_file() or (path / STAMPS_FILE).is_file():
        return True
    images = path / IMAGES_DIR
    return images.is_dir() and any(p.suffix.lower() in IMAGE_SUFFIXES and is_number(p.stem) for p in images.iterdir())


def settings_from_side_file(path: Path | None, config: DatasetConfig | None,
                            where: Path | str) -> tuple[dict[str, Any], dict[str, Any]]:
    """radar.yaml + config overrides -> (RadarSettings fields without the image size, reader options)."""
    data = read_yaml_mapping(path) if path is not None else {}
    unknown = set(data) - _SETTING_KEYS - _OPTION_KEYS
    if unknown:
        raise DataError(f"unknown keys {sorted(unknown)} (known: {sorted(_SETTING_KEYS | _OPTION_KEYS)})", path)
    settings = {k: data[k] for k in _SETTING_KEYS if data.get(k) is not None}
    if config is not None:
        settings.update({k: getattr(config, k) for k in RADAR_OVERRIDES if getattr(config, k) is not None})
    if "resolution_m" not in settings:
        raise DataError(f"the radar resolution is unknown: write 'resolution_m: <metres per pixel>' in {SIDE_FILE} "
                        "beside the data, or set dataset.resolution_m in the config", where)
    settings = check_radar_numbers(settings, path or where)
    rotate = data.get("rotate_deg", 0) or 0
    if isinstance(rotate, bool) or not isinstance(rotate, (int, float)) or rotate % 90:
        raise DataError(f"rotate_deg must be 0, 90, 180 or 270, got {rotate!r}", path)
    if not isinstance(data.get("flip_lr", False), bool):
        raise DataError(f"flip_lr must be true or false, got {data['flip_lr']!r}", path)
    rotate, flip = orientation_from(config, int(rotate), bool(data.get("flip_lr", False)))
    options = {"rotate_deg": rotate, "flip_lr": flip, "radar_topic": data.get("radar_topic"),
               "gps_topic": data.get("gps_topic"), "name": plain_name(data.get("name"), path),
               TIMING_STATED: [k for k in TIMING_FIELDS if data.get(k) is not None],
               "stamp_unit": (config.stamp_unit if config is not None and config.stamp_unit != "auto"
                              else data.get("stamp_unit", "auto"))}
    if options["stamp_unit"] not in ("auto", *STAMP_FACTORS_NS):
        raise DataError(f"stamp_unit must be auto, ns, us, ms or s, got {options['stamp_unit']!r}", path)
    options["geodetic_origin"] = geodetic_origin(data.get("geodetic_origin"), path)
    return settings, options


def plain_name(value: Any, path: Path | None) -> str | None:
    """radar.yaml's ``name`` (it names the run folders under --out): text that is one plain folder name, never
    a path (``../x``, ``/srv/x``) that would put the results outside the output folder."""
    if value is None:
        return None
    if not isinstance(value, str) or not value.strip():
        raise DataError(f"name must be text (the sequence's folder name in the results), got {value!r}", path)
    if not is_plain_name(value):
        raise DataError(f"name must be a plain folder name, without '/', '\\', '..' or a leading '.', got "
                        f"{value!r}: it names the run folders under --out", path)
    return value


_TIME_COLUMNS = {f"stamp_{u}": u for u in STAMP_FACTORS_NS} | {f"time_{u}": u for u in STAMP_FACTORS_NS}
_LAT = ("lat_deg", "lat", "latitude")
_LON = ("lon_deg", "lon", "longitude")
_ALT = ("alt_m", "alt", "altitude")


def _column(header: list[str], names: tuple[str, ...] | list[str]) -> int | None:
    return next((header.index(n) for n in names if n in header), None)


def read_gps_csv(path: Path) -> GpsTrack:
    """gps.csv with a header: stamp_ns (or stamp_us/ms/s), lat_deg, lon_deg, optional alt_m."""
    header, rows = read_header_table(path)
    t_col = _column(header, list(_TIME_COLUMNS))
    lat_col, lon_col, alt_col = _column(header, _LAT), _column(header, _LON), _column(header, _ALT)
    if t_col is None or lat_col is None or lon_col is None:
        raise DataError(f"header {header} must name a time column ({'/'.join(_TIME_COLUMNS)[:60]}...), "
                        "lat_deg and lon_deg", path, 1)
    unit = _TIME_COLUMNS[header[t_col]]
    if not rows:
        raise DataError("no GPS rows", path)
    stamps = np.array([stamp_to_ns(f[t_col], unit, path, line, header[t_col]) for line, f in rows], np.int64)
    lat = np.array([to_float(f[lat_col], path, line, "lat_deg") for line, f in rows])
    lon = np.array([to_float(f[lon_col], path, line, "lon_deg") for line, f in rows])
    for la, lo, (line, _) in zip(lat, lon, rows):
        check_lat_lon(float(la), float(lo), path, line)
    alt = np.array([to_float(f[alt_col], path, line, "alt_m") for line, f in rows]) if alt_col is not None else None
    return sorted_gps(stamps, lat, lon, alt, None, path, [line for line, _ in rows])



def _listed_images(stamps_file: Path, image_dir: Path, on_disk: list[Path],
                   default_unit: str) -> tuple[np.ndarray, str, list[Path], int]:
    """The images ``stamps_file`` lists, in stamp order: (stamps ns, unit, files, listed without an image)."""
    header, rows = read_header_table(stamps_file)
    f_col, t_col = _column(header, ("file", "filename", "image")), _column(header, list(_TIME_COLUMNS) + ["stamp"])
    if f_col is None or t_col is None:
        raise DataError(f"header {header} must be 'file,stamp_ns' (or stamp_us / stamp_ms / stamp_s)",
                        stamps_file, 1)
    if not rows:
        raise DataError("no rows", stamps_file)
    lines = [line for line, _ in rows]
    unit = _TIME_COLUMNS.get(header[t_col], default_unit)
    stamps, unit = stamps_to_ns([f[t_col] for _, f in rows], unit, stamps_file, lines, header[t_col])
    files = [image_dir / f[f_col] for _, f in rows]
    keep = check_sorted(stamps, stamps_file, lines, "image stamps")
    stamps, files, lines = stamps[keep], [files[i] for i in keep], [lines[i] for i in keep]
    missing = [i for i, p in enumerate(files) if not p.is_file()]
    if missing:
        log.warning("%s:%d: %d listed images do not exist (first %s); they keep their slots and count as "
                    "unreadable", stamps_file, lines[missing[0]], len(missing), files[missing[0]].name)
    unlisted = sorted(set(on_disk) - set(files))
    if unlisted:
        log.warning("%s: %d images are not listed in %s (first %s) and are not used", image_dir,
                    len(unlisted), STAMPS_FILE, unlisted[0].name)
    return stamps, unit, files, len(missing)


def _image_dir(root: Path) -> Path:
    return root / IMAGES_DIR if (root / IMAGES_DIR).is_dir() else root


class FolderSequence(ImageFolderSequence):
    format_name = "folder"

    def __init__(self, root: str | Path, config: DatasetConfig | None = None):
        root = Path(root)
        side = root / SIDE_FILE
        settings, opts = settings_from_side_file(side if side.is_file() else None, config, root)
        image_dir = _image_dir(root)
        on_disk = sorted(p for p in image_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES
                         and not p.name.startswith("."))  # not macOS's '._<name>' resource forks
        stamps_file = root / STAMPS_FILE
        n_missing = 0
        if stamps_file.is_file():
            stamps, unit, files, n_missing = _listed_images(stamps_file, image_dir, on_disk, opts["stamp_unit"])
            source = STAMPS_FILE
        else:
            if not on_disk:
                raise DataError(f"no images ({', '.join(IMAGE_SUFFIXES)})", image_dir)
            bad = [p for p in on_disk if not DECIMAL_STAMP.fullmatch(p.stem)]
            if bad:
                raise DataError(f"image file names must be timestamps (or add {STAMPS_FILE}); e.g. {bad[0].name}",
                                image_dir)
            stamps, unit = stamps_to_ns([p.stem for p in on_disk], opts["stamp_unit"], image_dir, None,
                                        "file-name stamp")
            order = np.argsort(stamps, kind="stable")
            files, stamps = drop_repeated_images([on_disk[i] for i in order], stamps[order])
            source = "file names"
        present = [p for p in files if p.is_file()]
        if not present:
            raise DataError("none of the listed images exists", root)
        size = first_image_size(present, image_dir)
        radar = RadarSettings(**{**settings, "image_size_px": size,
                                 "max_range_m": settings.get("max_range_m") or settings["resolution_m"] * size / 2})
        check_ranges(radar, side if side.is_file() else root, config, from_file="min_range_m" in settings)
        gps = read_gps_csv(root / GPS_FILE) if (root / GPS_FILE).is_file() else None
        if gps is None:
            log.warning("%s: no %s; the run has no GPS reference", root, GPS_FILE)
        check_gps_overlap(stamps, gps, root / GPS_FILE)
        n = limit_frames(config, len(files))
        super().__init__(opts["name"] or root.name, files[:n], stamps[:n], radar, gps=gps,
                         geodetic_origin=opts.get("geodetic_origin"),
                         metadata={"frame_order": source, "stamp_unit": unit, "listed_without_image": n_missing,
                                   TIMING_STATED: opts[TIMING_STATED]},
                         rotate_deg=opts["rotate_deg"], flip_lr=opts["flip_lr"])
