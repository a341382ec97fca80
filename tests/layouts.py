"""Test helpers that write tiny sequences in each exact on-disk layout the readers support.

Every frame carries two targets placed in the heading-up convention (bow target straight ahead,
brighter starboard target to the right) and its own index encoded as the brightness of a corner
block, so tests can check orientation and that frames never shift against their stamps.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from xpress_slam.geodesy import LocalFrame
from xpress_slam.geometry import yaw_to_quaternion

T0_NS = 1_625_124_349_160_000_000  # a Unix time in 2021, in ns
FRAME_DT_NS = 2_500_000_000  # 24 rpm
ORIGIN = (36.0061, 129.3781)  # near Pohang
BOW_VALUE, STARBOARD_VALUE = 180, 250
TARGET_OFFSET_FRACTION = 0.3
CORNER_PX = 6


@dataclass
class Layout:
    """What a helper wrote: the path to open and the truth to compare with."""

    path: Path
    stamps_ns: np.ndarray
    images: list[np.ndarray]
    """Heading-up uint8 images as the reader must return them."""
    gps_stamps_ns: np.ndarray | None = None
    lat_deg: np.ndarray | None = None
    lon_deg: np.ndarray | None = None
    truth_xy: np.ndarray | None = None
    """True ENU positions at gps_stamps_ns (origin = first fix), where a helper knows them."""
    extra: dict = field(default_factory=dict)


def target_positions(size: int) -> dict[str, tuple[int, int]]:
    """(row, col) of the bow and starboard targets in a heading-up image of ``size`` px."""
    c = (size - 1) // 2
    off = int(size * TARGET_OFFSET_FRACTION)
    return {"bow": (c - off, c), "starboard": (c, c + off)}


def frame_index_of(image: np.ndarray) -> int:
    """The index (modulo 240) a helper encoded in the top-left corner block of a heading-up image."""
    return int(np.median(image[:CORNER_PX, :CORNER_PX])) - 10


def radar_image(size: int, index: int) -> np.ndarray:
    """A heading-up frame: dark sea, a bow target, a brighter starboard target, the index in a corner."""
    img = np.full((size, size), 5, np.uint8)
    pos = target_positions(size)
    for key, value in (("bow", BOW_VALUE), ("starboard", STARBOARD_VALUE)):
        r, c = pos[key]
        img[r - 2:r + 3, c - 2:c + 3] = value
    img[:CORNER_PX, :CORNER_PX] = 10 + index % 240
    return img


def find_targets(image: np.ndarray) -> dict[str, tuple[int, int]]:
    """(row, col) of the bow and starboard targets found by their brightness in a returned frame."""
    out = {}
    for key, value in (("bow", BOW_VALUE), ("starboard", STARBOARD_VALUE)):
        rows, cols = np.nonzero(image == value)
        out[key] = (int(np.round(rows.mean())), int(np.round(cols.mean()))) if len(rows) else (-1, -1)
    return out


def track(n: int, dt_ns: int = 1_000_000_000, t0_ns: int = T0_NS - 1_000_000_000) -> tuple[np.ndarray, np.ndarray]:
    """GPS stamps and an ENU track (m) starting at the origin: east, then a turn to the north."""
    stamps = t0_ns + np.arange(n, dtype=np.int64) * dt_ns
    s = np.arange(n) * 4.0  # 4 m/s
    xy = np.stack([np.where(s < 40, s, 40 + 15 * np.sin((s - 40) / 15)),
                   np.where(s < 40, 0.0, 15 - 15 * np.cos((s - 40) / 15))], axis=-1)
    return stamps, xy


def _gps(n_frames: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    n = int(n_frames * FRAME_DT_NS / 1e9) + 4
    stamps, xy = track(n)
    lat, lon = LocalFrame(*ORIGIN).to_geodetic(xy[:, 0], xy[:, 1])
    return stamps, lat, lon, xy


def _frames(n: int, size: int) -> tuple[np.ndarray, list[np.ndarray]]:
    return T0_NS + np.arange(n, dtype=np.int64) * FRAME_DT_NS, [radar_image(size, i) for i in range(n)]


def _write_png(path: Path, image: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), image), path


# ------------------------------------------------------------------------------------------------ MOANA

def write_moana(root: Path, n: int = 5, size: int = 256, bits: int = 8, data_stamp: bool = True,
                gt_header: bool = False, covariance: bool = True) -> Layout:
    """sensor_data/X_band_radar/<stamp_ns>.png (+ data_stamp.csv with other sensors, + gt_pose.csv)."""
    root = Path(root)
    stamps, images = _frames(n, size)
    for s, img in zip(stamps, images):
        native = img.astype(np.uint16) * 257 if bits == 16 else img
        _write_png(root / "sensor_data" / "X_band_radar" / f"{s}.png", native)
    if data_stamp:
        rows = [(int(s), "X_band_radar") for s in stamps] + [(int(s) + 1000, "LiDAR") for s in stamps]
        rows.sort()
        (root / "data_stamp.csv").write_text("".join(f"{s},{k}\n" for s, k in rows))
    g_stamps, lat, lon, xy = _gps(n)
    lines = ["stamp_ns,lat,lon,alt," + ",".join(f"c{i}" for i in range(9)) + "\n"] if gt_header else []
    for t, la, lo in zip(g_stamps, lat, lon):
        cov = ",".join(["0.01", "0", "0", "0", "0.01", "0", "0", "0", "0.04"]) if covariance else ""
        lines.append(f"{t},{la:.9f},{lo:.9f},1.5" + (f",{cov}" if covariance else "") + "\n")
    (root / "gt_pose.csv").write_text("".join(lines))
    return Layout(root, stamps, images, g_stamps, lat, lon, xy)


# ------------------------------------------------------------------------------------------------ Pohang

def write_pohang(root: Path, n: int = 5, size: int = 256, gps: bool = True, baseline: bool = True,
                 baseline_rotation_deg: float = 30.0, seq_first: bool = False) -> Layout:
    """radar/images/<seq>.png (dark echoes on white), radar/timestamp.txt, navigation/gps.txt, baseline.txt."""
    root = Path(root)
    stamps, images = _frames(n, size)
    lines = []
    for i, (s, img) in enumerate(zip(stamps, images)):
        seq = 14 + i
        _write_png(root / "radar" / "images" / f"{seq:06d}.png", 255 - img)  # native polarity: inverted
        t = f"{s // 1_000_000_000}.{s % 1_000_000_000:09d}"
        lines.append(f"{seq:06d}\t{t}\n" if seq_first else f"{t}\t{seq:06d}\n")
    (root / "radar" / "timestamp.txt").write_text("".join(lines))
    layout = Layout(root, stamps, images)
    (root / "navigation").mkdir(parents=True, exist_ok=True)
    if gps:
        g_stamps, lat, lon, xy = _gps(n)
        rows = []
        for t, la, lo in zip(g_stamps, lat, lon):
            ts = f"{t // 1_000_000_000}.{t % 1_000_000_000:09d}"
            rows.append("\t".join([ts, "043000.00", f"{la:.9f}", "N", f"{lo:.9f}", "E", "90.0", "4", "12", "0.8",
                                   "3.2"]) + "\n")
        (root / "navigation" / "gps.txt").write_text("".join(rows))
        layout.gps_stamps_ns, layout.lat_deg, layout.lon_deg, layout.truth_xy = g_stamps, lat, lon, xy
        if baseline:
            # the same track in an unknown local frame: rotated and shifted
            a = np.radians(baseline_rotation_deg)
            rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
            bxy = xy @ rot.T + np.array([100.0, -50.0])
            yaw_enu = np.arctan2(np.gradient(xy[:, 1]), np.gradient(xy[:, 0]))
            q = yaw_to_quaternion(yaw_enu + a)
            b_rows = []
            for t, (bx, by), qq in zip(g_stamps, bxy, q):
                ts = f"{t // 1_000_000_000}.{t % 1_000_000_000:09d}"
                b_rows.append("\t".join([ts, f"{bx:.4f}", f"{by:.4f}", "0.0", *(f"{v:.8f}" for v in qq)]) + "\n")
            (root / "navigation" / "baseline.txt").write_text("".join(b_rows))
            layout.extra["yaw_enu"] = yaw_enu
    return layout


# ------------------------------------------------------------------------------------------------ bags

def _bag_messages(typestore, ros1: bool, n: int, size: int, compressed: bool):
    t = typestore.types
    Time, Header = t["builtin_interfaces/msg/Time"], t["std_msgs/msg/Header"]
    stamps, images = _frames(n, size)

    def header(stamp: int, frame: str):
        kw = {"seq": 0} if ros1 else {}
        return Header(**kw, stamp=Time(sec=int(stamp // 1_000_000_000), nanosec=int(stamp % 1_000_000_000)),
                      frame_id=frame)

    radar = []
    for s, img in zip(stamps, images):
        if compressed:
            data = np.frombuffer(cv2.imencode(".png", img)[1].tobytes(), np.uint8)
            msg = t["sensor_msgs/msg/CompressedImage"](header=header(s, "radar"), format="mono8; png compressed",
                                                       data=data)
        else:
            msg = t["sensor_msgs/msg/Image"](header=header(s, "radar"), height=size, width=size, encoding="mono8",
                                             is_bigendian=0, step=size, data=img.reshape(-1).copy())
        radar.append((int(s), msg))
    g_stamps, lat, lon, xy = _gps(n)
    fixes = []
    for s, la, lo in zip(g_stamps, lat, lon):
        msg = t["sensor_msgs/msg/NavSatFix"](
            header=header(s, "gps"), status=t["sensor_msgs/msg/NavSatStatus"](status=0, service=1),
            latitude=float(la), longitude=float(lo), altitude=2.0, position_covariance=np.eye(3).reshape(-1) * 4.0,
            position_covariance_type=2)
        fixes.append((int(s), msg))
    return stamps, images, radar, fixes, (g_stamps, lat, lon, xy)


def write_rosbag(path: Path, version: int = 1, n: int = 4, size: int = 128, compressed: bool = False,
                 gps: bool = True, radar_topic: str = "/radar/image", gps_topic: str = "/gps/fix",
                 record_delay_ns: int = 50_000_000, resolution_m: float | None = 2.0,
                 storage: str = "sqlite3") -> Layout:
    """A ROS1 .bag (version 1) or ROS2 bag folder (version 2, ``storage`` sqlite3 or mcap) written with rosbags.

    Messages are recorded ``record_delay_ns`` after their header stamp. With ``resolution_m`` a
    radar.yaml is written beside the bag.
    """
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    msgtype = "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image"
    if version == 1:
        from rosbags.rosbag1 import Writer
        typestore = get_typestore(Stores.ROS1_NOETIC)
        serialize = typestore.serialize_ros1
        writer = Writer(path)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer
        typestore = get_typestore(Stores.ROS2_HUMBLE)
        serialize = typestore.serialize_cdr
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=8, storage_plugin=plugin)
    stamps, images, radar, fixes, g = _bag_messages(typestore, version == 1, n, size, compressed)
    with writer:
        rc = writer.add_connection(radar_topic, msgtype, typestore=typestore)
        gc = writer.add_connection(gps_topic, "sensor_msgs/msg/NavSatFix", typestore=typestore) if gps else None
        events = [(s + record_delay_ns, 0, rc, m, msgtype) for s, m in radar]
        if gps:
            events += [(s + record_delay_ns, 1, gc, m, "sensor_msgs/msg/NavSatFix") for s, m in fixes]
        for t, _, conn, msg, mt in sorted(events, key=lambda e: (e[0], e[1])):
            writer.write(conn, t, serialize(msg, mt))
    if resolution_m is not None:
        (path.parent / "radar.yaml").write_text(f"resolution_m: {resolution_m}\nmin_range_m: 10\n")
    layout = Layout(path, stamps, images)
    if gps:
        layout.gps_stamps_ns, layout.lat_deg, layout.lon_deg, layout.truth_xy = g
    return layout


# ------------------------------------------------------------------------------------------------ folder

def write_folder(root: Path, n: int = 5, size: int = 256, names: str = "stamp_ns", gps: bool = True,
                 resolution_m: float = 1.5, extra_yaml: str = "") -> Layout:
    """radar.yaml + images/<stamp>.png (names: 'stamp_ns', 'stamp_s' or 'csv' for timestamps.csv) + gps.csv."""
    root = Path(root)
    stamps, images = _frames(n, size)
    csv_rows = ["file,stamp_ns\n"]
    for i, (s, img) in enumerate(zip(stamps, images)):
        if names == "stamp_ns":
            name = f"{s}.png"
        elif names == "stamp_s":
            name = f"{s // 1_000_000_000}.{s % 1_000_000_000:09d}.png"
        else:
            name = f"scan_{i:04d}.png"
            csv_rows.append(f"{name},{s}\n")
        _write_png(root / "images" / name, img)
    if names == "csv":
        (root / "timestamps.csv").write_text("".join(csv_rows))
    (root / "radar.yaml").write_text(f"resolution_m: {resolution_m}\nmin_range_m: 10\n{extra_yaml}")
    layout = Layout(root, stamps, images)
    if gps:
        g_stamps, lat, lon, xy = _gps(n)
        rows = ["stamp_ns,lat_deg,lon_deg,alt_m\n"] + [f"{t},{la:.9f},{lo:.9f},2.0\n"
                                                      for t, la, lo in zip(g_stamps, lat, lon)]
        (root / "gps.csv").write_text("".join(rows))
        layout.gps_stamps_ns, layout.lat_deg, layout.lon_deg, layout.truth_xy = g_stamps, lat, lon, xy
    return layout
