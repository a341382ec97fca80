"""Pohang Canal dataset layout (Chung et al., IJRR 2023): reader.

::

    <Sequence>/radar/images/<seq>.png        radar scans, e.g. 000014.png
    <Sequence>/radar/timestamp.txt           rows "<unix_seconds.fraction>\\t<seq>" (column order detected)
    <Sequence>/navigation/gps.txt            11 tab-separated values per row (columns: ``LAYOUT``, unverified)
    <Sequence>/navigation/baseline.txt       optional: 8 values per row, a fused reference trajectory
                                             (t x y z qx qy qz qw: unverified)

Assumptions (none could be checked on real files): the orientation, polarity, resolution and antenna
turn can be stated in the ``dataset`` config section, the file layout is ``LAYOUT``:

* Images are square Cartesian scans, heading-up, bow at the top, starboard to the right, own ship at
  the centre (``dataset.rotate_deg`` / ``dataset.flip_lr`` fix another orientation).
* Echoes are dark on a bright background, so images are inverted on load (``dataset.inverted``).
* 0.81 m/px (``LAYOUT.resolution_m``; ``dataset.resolution_m`` overrides every format).
* The antenna turns clockwise at 24 rpm and a stamp names the middle of its turn (``TURN``).
* ``gps.txt`` columns after a third-party reader: ``time gps_time lat N/S lon E/W heading quality
  n_sat hdop alt`` (``LAYOUT.gps_columns``); latitude/longitude in NMEA ``ddmm.mmmm`` are
  detected (every value out of the degree range) and converted, or forced by ``angle_format``.
* ``baseline.txt`` is in an unknown local metric frame. It becomes ``ground_truth`` only when a
  rigid 2-D fit to the GPS track (in the ENU frame of the first GPS fix) leaves an RMS residual below
  ``LAYOUT.baseline_max_rms_m``; otherwise it is kept as ``metadata["baseline"]`` only.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Literal

import numpy as np

from pydantic import BaseModel, Field

from ..errors import DataError
from ..geodesy import LocalFrame
from ..geometry import fit_rigid_2d, quaternion_to_yaw, wrap_angle
from ..types import GpsTrack, RadarSettings, Trajectory
from .base import (ImageFolderSequence, apply_overrides, check_gps_overlap, check_lat_lon, check_ranges, check_sorted,
                   first_image_size, limit_frames, orientation_from, parse_rows, sorted_gps, stamp_to_ns, to_float,
                   to_int)
from .config import DatasetConfig

log = logging.getLogger(__name__)


class PohangGpsColumns(BaseModel):
    """0-based columns of ``navigation/gps.txt`` (11 tab-separated values per row; unverified).

    Default after a third-party reader of the dataset: ``time gps_time lat N/S lon E/W heading
    quality n_sat hdop alt``. Hemisphere and quality columns may be ``None`` when absent.
    """

    n_columns: int = Field(11, gt=0, description="Values per row; other counts are an error naming the line.")
    time: int = Field(0, ge=0, description="Unix time in seconds (same clock as radar/timestamp.txt).")
    lat: int = Field(2, ge=0, description="Latitude (decimal degrees, or NMEA ddmm.mmmm: see angle_format).")
    lat_hemisphere: int | None = Field(3, ge=0, description="Column holding N/S, or None.")
    lon: int = Field(4, ge=0, description="Longitude (as lat).")
    lon_hemisphere: int | None = Field(5, ge=0, description="Column holding E/W, or None.")
    alt: int | None = Field(10, ge=0, description="Altitude in metres, or None.")
    quality: int | None = Field(7, ge=0, description="GGA fix quality; rows below min_quality are dropped.")
    min_quality: int = Field(1, description="Smallest accepted fix quality (GGA: 0 = no fix).")
    angle_format: Literal["auto", "deg", "nmea"] = Field(
        "auto", description="Degrees or NMEA ddmm.mmmm; auto: NMEA when every value is out of degree range.")


class PohangLayout(BaseModel):
    """The Pohang Canal dataset's layout details that could not be checked on real files (our best reading
    of its documentation and tools); ``LAYOUT`` is the one the reader uses."""

    resolution_m: float = Field(0.81, gt=0, description="Metres per pixel (unverified; from a third-party comment; "
                                "dataset.resolution_m overrides).")
    max_range_m: float | None = Field(None, gt=0, description="None = half the image width times the resolution.")
    gps_columns: PohangGpsColumns = Field(default_factory=lambda: PohangGpsColumns(),
                                          description="Columns of navigation/gps.txt (unverified).")
    baseline_columns: list[str] = Field(
        ["t", "x", "y", "z", "qx", "qy", "qz", "qw"],
        description="Meaning of the 8 values of navigation/baseline.txt (unverified).")
    baseline_max_rms_m: float = Field(
        10.0, gt=0, description="baseline.txt is ground truth only if a rigid fit to GPS leaves less RMS.")


LAYOUT = PohangLayout()
"""The layout the reader assumes (resolution, ``gps.txt`` and ``baseline.txt`` columns, the baseline's fit);
another reading of the dataset's files is a different ``PohangLayout`` here, not a config setting."""

IMAGES_DIR = Path("radar") / "images"
STAMP_FILE = Path("radar") / "timestamp.txt"
GPS_FILE = Path("navigation") / "gps.txt"
BASELINE_FILE = Path("navigation") / "baseline.txt"
MIN_RANGE_M = 20.0
"""Blind zone used for Pohang (unverified; override with dataset.min_range_m)."""
TURN = {"rotation_rpm": 24.0, "rotation_direction": "clockwise", "stamp_moment": "middle"}
"""The antenna's turn (unverified: 24 rpm is the usual X-band speed, 20-48 rpm on marine radars; clockwise
as on practically every marine radar; the moment a row of radar/timestamp.txt names is unknown - the
middle keeps a wrong guess within half a turn; radar/timestamp_deg.txt, per-azimuth timing of unverified
content, is not read). Override with dataset.rotation_rpm / rotation_direction / stamp_moment."""


def is_pohang(path: Path) -> bool:
    return (Path(path) / IMAGES_DIR).is_dir()


def _delimiter_of(path: Path) -> str | None:
    """Tab when the file uses tabs, else any whitespace."""
    with path.open("r", encoding="utf-8", errors="replace") as fh:
        head = fh.read(4096)
    return "\t" if "\t" in head else None


def read_radar_stamps(path: Path) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """radar/timestamp.txt -> (stamps_ns, seq numbers, line numbers), rows in file order.

    The documented order is ``<unix_seconds>\\t<seq>``; the dataset's own player reads other
    timestamp files as ``<seq>\\t<time>``, so the column that holds Unix seconds is detected.
    """
    rows = parse_rows(path, 2, delimiter=_delimiter_of(path))
    if not rows:
        raise DataError("no rows", path)
    first_line, first = rows[0]
    time_col = 0 if "." in first[0] or to_float(first[0], path, first_line, "value") > 1e8 else 1
    if time_col == 1 and not ("." in first[1] or to_float(first[1], path, first_line, "value") > 1e8):
        raise DataError("neither column looks like Unix seconds (expected '<unix_seconds>\\t<seq>')", path,
                        first_line)
    stamps = np.array([stamp_to_ns(f[time_col], "s", path, line, "unix seconds") for line, f in rows], np.int64)
    seqs = np.array([to_int(f[1 - time_col].split(".")[0], path, line, "sequence number") for line, f in rows])
    return stamps, seqs, [line for line, _ in rows]


def _nmea_to_deg(value: np.ndarray) -> np.ndarray:
    """NMEA ddmm.mmmm (or dddmm.mmmm) -> decimal degrees."""
    v = np.abs(value)
    deg = np.floor(v / 100.0)
    return np.sign(value) * (deg + (v - deg * 100.0) / 60.0)


def read_pohang_gps(path: Path, cfg: PohangLayout) -> GpsTrack | None:
    """navigation/gps.txt -> GpsTrack, with the columns of ``cfg.gps_columns``; None if no valid fix."""
    cols = cfg.gps_columns
    used = [c for c in (cols.time, cols.lat, cols.lon, cols.lat_hemisphere, cols.lon_hemisphere, cols.alt,
                        cols.quality) if c is not None]
    if max(used) >= cols.n_columns:
        raise DataError(f"datasets.pohang.LAYOUT.gps_columns name column {max(used)} but n_columns is {cols.n_columns}", path)
    rows = parse_rows(path, cols.n_columns, delimiter=_delimiter_of(path))
    stamps, lat, lon, alt, lines = [], [], [], [], []
    dropped = 0
    for line, f in rows:
        if cols.quality is not None:
            q = to_float(f[cols.quality], path, line, "fix quality")
            if q < cols.min_quality:
                dropped += 1
                continue
        stamps.append(stamp_to_ns(f[cols.time], "s", path, line, "unix seconds"))
        la, lo = to_float(f[cols.lat], path, line, "latitude"), to_float(f[cols.lon], path, line, "longitude")
        if cols.lat_hemisphere is not None and f[cols.lat_hemisphere].upper() == "S":
            la = -la
        if cols.lon_hemisphere is not None and f[cols.lon_hemisphere].upper() == "W":
            lo = -lo
        lat.append(la)
        lon.append(lo)
        alt.append(to_float(f[cols.alt], path, line, "altitude") if cols.alt is not None else 0.0)
        lines.append(line)
    if dropped:
        log.warning("%s: dropped %d of %d rows with fix quality below %d", path, dropped, len(rows), cols.min_quality)
    if not stamps:
        log.warning("%s: no GPS fix with quality >= %d; the run has no GPS reference", path, cols.min_quality)
        return None
    lat_a, lon_a = np.array(lat), np.array(lon)
    nmea = cols.angle_format == "nmea"
    if cols.angle_format == "auto" and np.all(np.abs(lat_a) >= 100.0) and np.all(np.abs(lon_a) > 180.0):
        # both out of the degree range everywhere: NMEA ddmm.mmmm (swapped columns fail the check below)
        log.warning("%s: latitude/longitude look like NMEA ddmm.mmmm; converting to degrees "
                    "(datasets.pohang.LAYOUT.gps_columns.angle_format forces one)", path)
        nmea = True
    if nmea:
        lat_a, lon_a = _nmea_to_deg(lat_a), _nmea_to_deg(lon_a)
    for la, lo, line in zip(lat_a, lon_a, lines):
        check_lat_lon(float(la), float(lo), path, line)
    return sorted_gps(np.array(stamps, np.int64), lat_a, lon_a, np.array(alt), None, path, lines)


def read_baseline(path: Path, cfg: PohangLayout) -> Trajectory:
    """navigation/baseline.txt -> planar Trajectory in the file's own frame (frame='pohang_baseline')."""
    names = list(cfg.baseline_columns)
    need = {"t", "x", "y"}
    if not need <= set(names):
        raise DataError(f"datasets.pohang.LAYOUT.baseline_columns must name t, x and y, got {names}", path)
    rows = parse_rows(path, len(names), delimiter=_delimiter_of(path))
    if not rows:
        raise DataError("no rows", path)
    col = {n: i for i, n in enumerate(names)}
    stamps = np.array([stamp_to_ns(f[col["t"]], "s", path, line, "unix seconds") for line, f in rows], np.int64)
    vals = {n: np.array([to_float(f[col[n]], path, line, n) for line, f in rows])
            for n in ("x", "y", "qx", "qy", "qz", "qw") if n in col}
    if {"qx", "qy", "qz", "qw"} <= set(vals):
        yaw = quaternion_to_yaw(np.stack([vals["qx"], vals["qy"], vals["qz"], vals["qw"]], axis=-1))
    elif "yaw" in col:
        yaw = np.array([to_float(f[col["yaw"]], path, line, "yaw") for line, f in rows])
    else:
        yaw = np.zeros(len(rows))
    order = check_sorted(stamps, path, [r[0] for r in rows], "baseline stamps")
    return Trajectory(stamps[order], vals["x"][order], vals["y"][order], yaw[order], frame="pohang_baseline")


def _fit_rigid_2d(src: np.ndarray, dst: np.ndarray, allow_reflection: bool) -> tuple[np.ndarray, np.ndarray, float]:
    """``geometry.fit_rigid_2d`` plus the RMS residual of the fit."""
    r, t = fit_rigid_2d(src, dst, allow_reflection)
    rms = float(np.sqrt(np.mean(np.sum((src @ r.T + t - dst) ** 2, axis=1))))
    return r, t, rms


def place_baseline(baseline: Trajectory, gps: GpsTrack, frame: LocalFrame,
                   max_rms_m: float) -> tuple[Trajectory | None, dict]:
    """The baseline in the ENU frame of ``frame`` by a rigid 2-D fit to the GPS, if the fit is good.

    A mirrored fit (e.g. a north-east-down file) is accepted too and undone. Returns the placed
    trajectory (or None) and a record of the fit for the metadata.
    """
    inside = (gps.stamps_ns >= baseline.stamps_ns[0]) & (gps.stamps_ns <= baseline.stamps_ns[-1])
    if inside.sum() < 3:
        return None, {"placed": False, "reason": "fewer than 3 GPS fixes inside the baseline's time span"}
    enu = frame.to_local(gps.lat_deg[inside], gps.lon_deg[inside])
    at = baseline.interpolate(gps.stamps_ns[inside])
    src = at.xy
    if np.ptp(src, axis=0).max() < 1.0:
        return None, {"placed": False, "reason": "the baseline does not move; its frame cannot be fitted"}
    fits = [(_fit_rigid_2d(src, enu, False), False), (_fit_rigid_2d(src, enu, True), True)]
    (r, t, rms), mirrored = min(fits, key=lambda f: f[0][2])
    record = {"placed": bool(rms <= max_rms_m), "fit_rms_m": round(rms, 3), "mirrored": mirrored,
              "rotation_deg": round(float(np.degrees(np.arctan2(r[1, 0], r[0, 0]))), 3),
              "fit_fixes": int(inside.sum())}
    if rms > max_rms_m:
        record["reason"] = f"rigid fit to GPS leaves RMS {rms:.1f} m > {max_rms_m} m"
        return None, record
    xy = baseline.xy @ r.T + t
    angle = np.arctan2(r[1, 0], r[0, 0])
    yaw = wrap_angle(angle - baseline.yaw) if mirrored else wrap_angle(angle + baseline.yaw)
    placed = Trajectory(baseline.stamps_ns, xy[:, 0], xy[:, 1], yaw, frame="enu")
    off = yaw_vs_course_deg(placed)
    record["yaw_vs_course_deg"] = None if off is None else round(off, 1)
    if off is not None and off > 45.0:
        log.warning("baseline yaw differs from the course over ground by %.0f deg (median, moving parts); "
                    "its quaternion convention may not be what datasets.pohang.LAYOUT.baseline_columns says", off)
    return placed, record


def yaw_vs_course_deg(traj: Trajectory, min_speed_mps: float = 1.0) -> float | None:
    """Median |yaw - course over ground| in degrees where the trajectory moves; None if it never does."""
    if len(traj) < 3:
        return None
    dt = np.diff(traj.stamps_ns) * 1e-9
    step = np.diff(traj.xy, axis=0)
    moving = (dt > 0) & (np.hypot(step[:, 0], step[:, 1]) > min_speed_mps * np.maximum(dt, 1e-9))
    if not moving.any():
        return None
    course = np.arctan2(step[moving, 1], step[moving, 0])
    mid_yaw = traj.yaw[:-1][moving] + 0.5 * wrap_angle(traj.yaw[1:][moving] - traj.yaw[:-1][moving])
    return float(np.degrees(np.median(np.abs(wrap_angle(mid_yaw - course)))))


def _image_files(images_dir: Path, seqs: np.ndarray, stamp_file: Path, lines: list[int]) -> tuple[list[Path], int, int]:
    """The image of each listed sequence number (a missing one keeps its slot, named like the others),
    how many listed frames have no image and how many images are not listed (both warned about)."""
    on_disk: dict[int, Path] = {}
    for p in images_dir.iterdir():
        if p.suffix.lower() == ".png":
            try:
                on_disk[int(p.stem)] = p
            except ValueError:
                log.warning("%s: file name is not a sequence number; ignored", p)
    if not on_disk:
        raise DataError("no .png radar images", images_dir)
    width = max(len(p.stem) for p in on_disk.values())
    files = [on_disk.get(int(s), images_dir / f"{int(s):0{width}d}.png") for s in seqs]
    missing = [i for i, s in enumerate(seqs) if int(s) not in on_disk]
    if missing:
        log.warning("%s:%d: %d listed frames have no image (first %s); they keep their slots and count as "
                    "unreadable", stamp_file, lines[missing[0]], len(missing), files[missing[0]].name)
    unlisted = sorted(set(on_disk) - set(int(s) for s in seqs))
    if unlisted:
        log.warning("%s: %d images have no timestamp row (first %s) and are not used", images_dir,
                    len(unlisted), on_disk[unlisted[0]].name)
    return files, len(missing), len(unlisted)


def _baseline_truth(path: Path, gps: GpsTrack | None, origin: tuple[float, float] | None, cfg: PohangLayout,
                    metadata: dict) -> Trajectory | None:
    """The baseline trajectory placed in ENU by the GPS as ground truth, or None when it cannot be
    (then it is kept as metadata only); ``metadata`` gets the baseline and the fit's record."""
    baseline = read_baseline(path, cfg)
    metadata["baseline"] = baseline
    truth = None
    if gps is not None and origin is not None:
        truth, record = place_baseline(baseline, gps, LocalFrame(*origin), cfg.baseline_max_rms_m)
    else:
        record = {"placed": False, "reason": "no GPS to fit the baseline's frame to"}
    metadata["baseline_fit"] = record
    if truth is None:
        log.warning("%s: kept as metadata only, not ground truth: %s", path, record["reason"])
    return truth


class PohangSequence(ImageFolderSequence):
    format_name = "pohang"

    def __init__(self, root: str | Path, config: DatasetConfig | None = None):
        root = Path(root)
        cfg = LAYOUT
        images_dir = root / IMAGES_DIR
        if not images_dir.is_dir():
            raise DataError(f"not a Pohang Canal sequence: no {IMAGES_DIR}/ folder", root)
        stamp_file = root / STAMP_FILE
        if not stamp_file.is_file():
            raise DataError(f"no {STAMP_FILE} (rows '<unix_seconds>\\t<seq>'); the frames have no times", root)
        stamps, seqs, lines = read_radar_stamps(stamp_file)
        keep = check_sorted(stamps, stamp_file, lines, "radar stamps")
        stamps, seqs, lines = stamps[keep], seqs[keep], [lines[i] for i in keep]

        files, n_missing, n_unlisted = _image_files(images_dir, seqs, stamp_file, lines)

        present = [p for p in files if p.is_file()]
        if not present:
            raise DataError("none of the listed frames has an image", stamp_file)
        size = first_image_size(present, images_dir)
        settings = RadarSettings(resolution_m=cfg.resolution_m,
                                 max_range_m=cfg.max_range_m or cfg.resolution_m * size / 2.0,
                                 min_range_m=MIN_RANGE_M, image_size_px=size, inverted=True, **TURN)
        settings = apply_overrides(settings, config)
        check_ranges(settings, root, config)
        rotate_deg, flip_lr = orientation_from(config)

        gps = read_pohang_gps(root / GPS_FILE, cfg) if (root / GPS_FILE).is_file() else None
        if gps is None and not (root / GPS_FILE).is_file():
            log.warning("%s: no %s; the run has no GPS reference", root, GPS_FILE)
        check_gps_overlap(stamps, gps, root / GPS_FILE)
        origin = (float(gps.lat_deg[0]), float(gps.lon_deg[0])) if gps is not None else None

        metadata: dict = {"listed_without_image": n_missing, "images_without_stamp": n_unlisted}
        truth = (_baseline_truth(root / BASELINE_FILE, gps, origin, cfg, metadata)
                 if (root / BASELINE_FILE).is_file() else None)
        n = limit_frames(config, len(files))
        super().__init__(root.name, files[:n], stamps[:n], settings, gps=gps, ground_truth=truth,
                         geodetic_origin=origin, metadata=metadata, rotate_deg=rotate_deg, flip_lr=flip_lr)
