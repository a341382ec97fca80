"""MOANA layout (Jang et al., IJRR 2025): reader and writer.

::

    <Sequence>/sensor_data/X_band_radar/<stamp_ns>.png   heading-up Cartesian X-band frames (8 or 16 bit)
    <Sequence>/data_stamp.csv                            optional rows "stamp_ns,sensor_folder_name"
    <Sequence>/gt_pose.csv                               rows stamp_ns,lat,lon,alt + 9 covariance values
                                                         (a header line is allowed; 4 columns also accepted)
    <Sequence>/radar_meta.yaml                           optional: radar settings, geodetic origin (ours)
    <Sequence>/true_pose.csv                             optional: stamp_ns,x_m,y_m,yaw_rad (simulator)

The simulator writes this layout, so one reader serves simulated and real sequences. Radar settings
come from, in order of precedence: the config's ``dataset`` section, ``radar_meta.yaml``, the folder
name or the config's ``moana_type`` ("port" -> Port settings, else Island), and the image size
(a size other than 2048 px keeps the range and scales the resolution). The antenna's turn (speed,
sense, which moment a stamp names) defaults to ``TURN`` (unverified for the real data; the simulator
writes its own into ``radar_meta.yaml``).

Frame order: the X_band_radar rows of ``data_stamp.csv`` when present, merged with the image file
names (a listed stamp without an image keeps its slot and raises ``FrameReadError`` when read; an
image not listed is read by its file name); the file names alone otherwise.
"""

from __future__ import annotations

import difflib
import logging
import re
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from ..errors import DataError, XpressSlamError
from ..types import TIMING_FIELDS, TIMING_STATED, GpsTrack, RadarSettings, Trajectory
from .base import (ImageFolderSequence, apply_overrides, check_gps_overlap, check_lat_lon, check_radar_numbers,
                   check_ranges, check_sorted, drop_repeated_images, first_image_size, geodetic_origin, limit_frames, match_stamps,
                   orientation_from, parse_rows, read_yaml_mapping, sorted_gps, stamp_to_ns, to_float,
                   warn_unless_ns)
from .config import DatasetConfig

log = logging.getLogger(__name__)

RADAR_DIR = Path("sensor_data") / "X_band_radar"
GT_FILE = "gt_pose.csv"
STAMP_FILE = "data_stamp.csv"
META_FILE = "radar_meta.yaml"
TRUE_POSE_FILE = "true_pose.csv"
SENSOR_NAME = "X_band_radar"
STAMP_TOLERANCE_MS = 100.0
"""A stamp of data_stamp.csv and an image file name this close in time are one frame (a turn of the antenna
takes 1.5 s or more, so no two frames are this close)."""

TURN = {"rotation_rpm": 24.0, "rotation_direction": "clockwise", "stamp_moment": "middle"}
"""The antenna's turn (unverified: the dataset does not state it). 24 rpm is the usual speed of an X-band
marine radar at these ranges (they turn at 20-48 rpm, 1.25-3 s per image); clockwise is the sense of
practically every marine radar; which moment of the turn a file's stamp names is unknown, and the
middle keeps the error of a wrong guess within half a turn. Set them in ``radar_meta.yaml`` or the
config's ``dataset`` section when known."""
ISLAND = RadarSettings(resolution_m=3.25, max_range_m=3328.0, min_range_m=75.0, image_size_px=2048, **TURN)
PORT = RadarSettings(resolution_m=2.44, max_range_m=2498.0, min_range_m=75.0, image_size_px=2048, **TURN)


def is_moana(path: Path) -> bool:
    return (Path(path) / RADAR_DIR).is_dir()


def _stamp_of(path: Path) -> int:
    if not path.stem.isascii() or not path.stem.isdigit():
        raise DataError("MOANA radar file names must be integer nanosecond timestamps (digits only)", path)
    return int(path.stem)


def read_gt_pose(path: Path) -> GpsTrack:
    """gt_pose.csv: stamp_ns,lat,lon,alt followed by 9 covariance values (a header line is allowed)."""
    rows = parse_rows(path, (4, 13), delimiter=",")
    if not rows:
        raise DataError("no GPS rows", path)
    n = len(rows)
    stamps = np.empty(n, np.int64)
    vals = np.empty((n, 3))
    cov = np.full((n, 3, 3), np.nan)
    for i, (line, f) in enumerate(rows):
        stamps[i] = stamp_to_ns(f[0], "ns", path, line, "stamp_ns")
        lat, lon = to_float(f[1], path, line, "lat"), to_float(f[2], path, line, "lon")
        check_lat_lon(lat, lon, path, line)
        vals[i] = (lat, lon, to_float(f[3], path, line, "alt"))
        if len(f) == 13:
            cov[i] = np.array([to_float(v, path, line, "covariance") for v in f[4:]]).reshape(3, 3)
    warn_unless_ns(stamps, path, "stamps")
    has_cov = not np.isnan(cov).all()
    return sorted_gps(stamps, vals[:, 0], vals[:, 1], vals[:, 2], cov if has_cov else None, path,
                      [r[0] for r in rows])


def read_true_pose(path: Path) -> Trajectory:
    rows = parse_rows(path, 4, delimiter=",")
    arr = np.array([[to_float(v, path, line, "value") for v in f] for line, f in rows]).reshape(-1, 4)
    return Trajectory(arr[:, 0].astype(np.int64), arr[:, 1], arr[:, 2], arr[:, 3], frame="enu")


def _read_data_stamp(path: Path) -> tuple[np.ndarray, list[int]]:
    rows = parse_rows(path, 2, delimiter=",")
    stamps, lines = [], []
    for line, (stamp, sensor) in rows:
        if sensor == SENSOR_NAME:
            stamps.append(stamp_to_ns(stamp, "ns", path, line, "stamp_ns"))
            lines.append(line)
    return np.array(stamps, np.int64), lines


META_KEYS = ("format", "radar", "geodetic_origin")
"""The top-level keys of radar_meta.yaml that the reader uses; any other is kept as metadata (the
simulator writes its summary and config there)."""


def _read_meta(path: Path) -> dict[str, Any]:
    """radar_meta.yaml; DataError for a radar setting outside the ``radar:`` section or a key that is a
    misspelling of one the reader uses (either would be ignored silently)."""
    meta = read_yaml_mapping(path)
    settings = set(RadarSettings.__dataclass_fields__)
    for key in meta:
        if key in META_KEYS:
            continue
        if key in settings:
            raise DataError(f"{key!r} is a radar setting: put it under 'radar:'", path)
        close = difflib.get_close_matches(str(key), [*META_KEYS, *settings], n=1, cutoff=0.8)
        if close:
            raise DataError(f"unknown key {key!r} (did you mean {close[0]!r}? known: {', '.join(META_KEYS)})", path)
    radar = meta.get("radar")
    if radar is not None and not isinstance(radar, dict):
        raise DataError("'radar:' must be a mapping of radar settings", path)
    return meta


def _name_says(name: str) -> str | None:
    low = name.lower()
    for kind in ("port", "island"):
        if re.search(rf"(?<![a-z]){kind}", low):  # "Port_01", "moana-port3", not "report"
            return kind
    return None


def sequence_type(root: Path, config: DatasetConfig | None = None) -> str:
    """'island' or 'port': from the config when set, else from the folder name (or its parent's), else island."""
    if config is not None and config.moana_type != "auto":
        return config.moana_type
    return _name_says(root.name) or _name_says(root.parent.name) or "island"


def default_settings(root: Path, image_size_px: int, kind: str | None = None) -> RadarSettings:
    """Island or Port settings (from ``kind`` or the folder name), scaled to the image size."""
    base = PORT if (kind or sequence_type(root)) == "port" else ISLAND
    if image_size_px == base.image_size_px:
        return base
    # keep the range, derive the resolution from a radius of half the image
    return RadarSettings(resolution_m=base.max_range_m / (image_size_px / 2.0), max_range_m=base.max_range_m,
                         min_range_m=base.min_range_m, image_size_px=image_size_px, **TURN)


def _image_files(radar_dir: Path) -> tuple[list[Path], np.ndarray]:
    """The radar PNGs of ``radar_dir`` and the stamps their names give, in stamp order."""
    files = sorted(p for p in radar_dir.iterdir() if p.suffix.lower() == ".png" and not p.name.startswith("."))
    # (hidden files: '._<name>' are macOS's resource forks beside the real images, not frames)
    if not files:
        raise DataError("no .png radar frames", radar_dir)
    stamps = np.array([_stamp_of(p) for p in files], np.int64)
    warn_unless_ns(stamps, radar_dir, "file names")
    order = np.argsort(stamps, kind="stable")
    return drop_repeated_images([files[i] for i in order], stamps[order])


def _listed_frames(stamp_file: Path, files: list[Path], stamps: np.ndarray, radar_dir: Path,
                   config: DatasetConfig | None) -> tuple[list[Path], np.ndarray, int] | None:
    """The frames in the order of ``data_stamp.csv``'s X_band_radar rows, merged with the image files
    (matched within ``STAMP_TOLERANCE_MS``): ``(files, stamps, listed without an image)``, or None when
    the file lists no radar stamp. A listed stamp without an image keeps its slot; an image not
    listed is placed by its file name."""
    listed, lines = _read_data_stamp(stamp_file)
    if not len(listed):
        return None
    keep = check_sorted(listed, stamp_file, lines, "X_band_radar stamps")
    listed = listed[keep]
    tol_ms = STAMP_TOLERANCE_MS
    match = match_stamps(listed, stamps, int(round(tol_ms * 1e6)))
    matched = match >= 0
    offsets = np.abs(listed[matched] - stamps[match[matched]])
    if np.any(offsets):
        log.warning("%s: %d listed X_band_radar stamps differ from their image file names by up to "
                    "%.3f ms (matched within %g ms); the listed stamps are used", stamp_file,
                    int(np.count_nonzero(offsets)), float(offsets.max()) * 1e-6, tol_ms)
    missing = listed[~matched]
    extra_idx = np.setdiff1d(np.arange(len(stamps)), match[matched])
    if len(missing):
        line = lines[int(keep[np.flatnonzero(listed == missing[0])[0]])]
        log.warning("%s:%d: %d listed X_band_radar stamps have no image (first %d); their frames "
                    "keep their slots and count as unreadable", stamp_file, line, len(missing), missing[0])
    if len(extra_idx):
        log.warning("%s: %d radar images are not listed (first %d.png); they are read by file name",
                    stamp_file, len(extra_idx), stamps[extra_idx[0]])
    slots = [(int(s), files[m] if m >= 0 else radar_dir / f"{int(s)}.png") for s, m in zip(listed, match)]
    slots += [(int(stamps[k]), files[k]) for k in extra_idx]
    slots.sort(key=lambda slot: slot[0])
    return [slot[1] for slot in slots], np.array([slot[0] for slot in slots], np.int64), int(len(missing))


def _settings(root: Path, meta: dict[str, Any], files: list[Path], kind: str,
              config: DatasetConfig | None) -> tuple[RadarSettings, dict[str, Any]]:
    """The radar settings (Island/Port defaults for the image size, then ``radar_meta.yaml``'s
    ``radar:`` section, then the config) and that section as read."""
    radar_meta = meta.get("radar", {}) or {}
    size = int(radar_meta.get("image_size_px") or first_image_size(files, root / RADAR_DIR))
    settings = default_settings(root, size, kind)
    known = set(RadarSettings.__dataclass_fields__)
    unknown = set(radar_meta) - known
    if unknown:
        raise DataError(f"unknown radar settings {sorted(unknown)} (known: {sorted(known)})", root / META_FILE)
    if radar_meta:
        radar_meta = check_radar_numbers(radar_meta, root / META_FILE)
        if "simulator" in meta and "intra_scan_motion" not in radar_meta:
            # written by a simulator version that rendered every turn from one pose
            radar_meta = {**radar_meta, "intra_scan_motion": False}
        settings = RadarSettings(**{**settings.__dict__, **radar_meta})
    settings = apply_overrides(settings, config)
    check_ranges(settings, root / META_FILE if radar_meta else root, config,
                 from_file=bool({"min_range_m", "max_range_m"} & set(radar_meta)))
    return settings, radar_meta


class MoanaSequence(ImageFolderSequence):
    format_name = "moana"

    def __init__(self, root: str | Path, config: DatasetConfig | None = None):
        root = Path(root)
        radar_dir = root / RADAR_DIR
        if not radar_dir.is_dir():
            raise DataError(f"not a MOANA sequence: no {RADAR_DIR}/ folder", root)
        files, stamps = _image_files(radar_dir)
        order_source, n_missing = "file names", 0
        listed = (_listed_frames(root / STAMP_FILE, files, stamps, radar_dir, config)
                  if (root / STAMP_FILE).is_file() else None)
        if listed is not None:
            (files, stamps, n_missing), order_source = listed, STAMP_FILE

        meta = _read_meta(root / META_FILE) if (root / META_FILE).is_file() else {}
        kind = sequence_type(root, config)
        settings, radar_meta = _settings(root, meta, files, kind, config)
        rotate_deg, flip_lr = orientation_from(config)

        gps = read_gt_pose(root / GT_FILE) if (root / GT_FILE).is_file() else None
        if gps is None:
            log.warning("%s: no %s; the run has no GPS reference", root, GT_FILE)
        check_gps_overlap(stamps, gps, root / GT_FILE)
        truth = read_true_pose(root / TRUE_POSE_FILE) if (root / TRUE_POSE_FILE).is_file() else None
        origin = geodetic_origin(meta.get("geodetic_origin"), root / META_FILE)
        n = limit_frames(config, len(files))
        files, stamps = files[:n], stamps[:n]
        metadata = {k: v for k, v in meta.items() if k != "radar"}
        source = META_FILE if radar_meta else f"{kind} defaults"
        if apply_overrides(RadarSettings(), config) != RadarSettings():
            source = f"config over {source}"
        metadata.update({"frame_order": order_source, "listed_without_image": n_missing, "sequence_type": kind,
                         "settings_source": source, TIMING_STATED: [k for k in TIMING_FIELDS if k in radar_meta]})
        super().__init__(root.name, files, stamps, settings, gps=gps, ground_truth=truth,
                         geodetic_origin=origin, metadata=metadata,
                         rotate_deg=rotate_deg, flip_lr=flip_lr)


class MoanaWriter:
    """Writes a sequence in the MOANA layout, frame by frame. Never writes into a non-empty folder."""

    def __init__(self, root: str | Path, png_compression: int = 3):
        self.root = Path(root)
        if self.root.exists() and any(self.root.iterdir()):
            raise XpressSlamError(f"{self.root}: folder exists and is not empty; choose another --out")
        (self.root / RADAR_DIR).mkdir(parents=True, exist_ok=True)
        self._stamps: list[int] = []
        self._png = [cv2.IMWRITE_PNG_COMPRESSION, int(png_compression)]

    def add_frame(self, stamp_ns: int, image: np.ndarray) -> Path:
        if image.dtype != np.uint8 or image.ndim != 2:
            raise ValueError("MOANA X-band frames are single-channel uint8")
        if self._stamps and stamp_ns <= self._stamps[-1]:
            raise ValueError("frame stamps must increase")
        path = self.root / RADAR_DIR / f"{int(stamp_ns)}.png"
        if not cv2.imwrite(str(path), image, self._png):
            raise XpressSlamError(f"{path}: could not write image")
        self._stamps.append(int(stamp_ns))
        return path

    def finish(self, settings: RadarSettings, gps: GpsTrack | None = None, ground_truth: Trajectory | None = None,
               geodetic_origin: tuple[float, float] | None = None, metadata: dict[str, Any] | None = None) -> Path:
        with (self.root / STAMP_FILE).open("w") as fh:
            for s in self._stamps:
                fh.write(f"{s},{SENSOR_NAME}\n")
        if gps is not None:
            write_gt_pose(self.root / GT_FILE, gps)
        if ground_truth is not None:
            with (self.root / TRUE_POSE_FILE).open("w") as fh:
                fh.write("stamp_ns,x_m,y_m,yaw_rad\n")
                for t, x, y, yaw in zip(ground_truth.stamps_ns, ground_truth.x, ground_truth.y, ground_truth.yaw):
                    fh.write(f"{int(t)},{x:.4f},{y:.4f},{yaw:.7f}\n")
        meta: dict[str, Any] = {"format": "moana", "radar": dict(settings.__dict__)}
        if geodetic_origin is not None:
            meta["geodetic_origin"] = [float(geodetic_origin[0]), float(geodetic_origin[1])]
        meta.update(metadata or {})
        (self.root / META_FILE).write_text(yaml.safe_dump(meta, sort_keys=False))
        return self.root


def write_gt_pose(path: Path, gps: GpsTrack) -> None:
    cov = gps.covariance if gps.covariance is not None else np.zeros((len(gps), 3, 3))
    alt = gps.alt_m if gps.alt_m is not None else np.zeros(len(gps))
    with Path(path).open("w") as fh:
        for i in range(len(gps)):
            c = ",".join(f"{v:.6g}" for v in cov[i].ravel())
            fh.write(f"{int(gps.stamps_ns[i])},{gps.lat_deg[i]:.9f},{gps.lon_deg[i]:.9f},{alt[i]:.3f},{c}\n")
