"""ROS1 (``.bag``) and ROS2 (folder with ``metadata.yaml``) bags through ``rosbags``, without ROS.

A bag must hold a radar image topic (``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage``,
square Cartesian scans centred on the ship) and may hold a ``sensor_msgs/NavSatFix`` topic. Topics
come from ``dataset.radar_topic`` / ``dataset.gps_topic`` (or ``radar.yaml``), else they are found by
message type (one topic of the type, or the one whose name contains "radar").

Radar settings a bag cannot carry come from a ``radar.yaml`` beside the bag (for ROS2: inside or
beside the bag folder), the same file as for a plain folder; ``resolution_m`` is required there or in
the config. Images are assumed heading-up with starboard to the right (``rotate_deg`` / ``flip_lr``
fix another orientation).

Memory: opening a bag reads it once to index the radar messages (bag time and rank among messages of
the same bag time), keeping only those two numbers and the GPS fixes; each frame is read back from
the bag when asked for (one indexed seek), so memory does not grow with the bag.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..errors import DataError, FrameReadError
from ..types import TIMING_STATED, GpsTrack, RadarFrame, RadarSettings, frame_index
from .base import (check_gps_overlap, check_ranges, check_sorted, check_square, decode_image_u8, frame_image,
                   limit_frames, sorted_gps, to_u8)
from .config import DatasetConfig
from .folder import SIDE_FILE, settings_from_side_file

log = logging.getLogger(__name__)

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
GPS_TYPE = "sensor_msgs/msg/NavSatFix"
STAMP_SOURCE = "header"
"""A message's time: 'header' = its header.stamp, the sensor's time (the bag's recording time when that is
zero); 'bag' = always the recording time."""
ROS2_STORAGE = (".db3", ".mcap")


def bag_path_of(path: Path) -> Path | None:
    """The bag a path names: a .bag file, a ROS2 bag folder, a folder holding one .bag; else None."""
    path = Path(path)
    if path.is_file():
        if path.suffix == ".bag":
            return path
        if path.suffix in ROS2_STORAGE and (path.parent / "metadata.yaml").is_file():
            return path.parent
        return None
    if path.is_dir():
        if (path / "metadata.yaml").is_file():
            return path
        bags = sorted(path.glob("*.bag"))
        if len(bags) == 1:
            return bags[0]
        subdirs = [p for p in path.iterdir() if p.is_dir() and (p / "metadata.yaml").is_file()]
        if len(subdirs) == 1 and not bags:
            return subdirs[0]
    return None


def is_rosbag(path: Path) -> bool:
    return bag_path_of(path) is not None


def _side_file(bag: Path) -> Path | None:
    for candidate in (bag.parent / SIDE_FILE, bag / SIDE_FILE if bag.is_dir() else None):
        if candidate is not None and candidate.is_file():
            return candidate
    return None


def _stamp_ns(msg: Any) -> int:
    stamp = msg.header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


_ENCODINGS = {  # encoding -> (channels, numpy dtype)
    "mono8": (1, np.uint8), "8uc1": (1, np.uint8), "mono16": (1, np.uint16), "16uc1": (1, np.uint16),
    "rgb8": (3, np.uint8), "bgr8": (3, np.uint8), "rgba8": (4, np.uint8), "bgra8": (4, np.uint8),
    "32fc1": (1, np.float32),
}


def image_msg_to_u8(msg: Any, where: str) -> np.ndarray:
    """sensor_msgs/Image or CompressedImage -> square uint8 image; FrameReadError naming ``where``."""
    if hasattr(msg, "format"):  # CompressedImage
        return decode_image_u8(np.asarray(msg.data, np.uint8), where)
    enc = msg.encoding.lower()
    if enc not in _ENCODINGS:
        raise FrameReadError(f"unsupported image encoding {msg.encoding!r} (known: {', '.join(_ENCODINGS)})", where)
    channels, dtype = _ENCODINGS[enc]
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, np.uint8)
    row_bytes = w * channels * dt.itemsize
    if h == 0 or w == 0 or step < row_bytes or data.size < h * step:
        raise FrameReadError(f"image data too short: {data.size} bytes for {w}x{h} {msg.encoding}", where)
    rows = data[: h * step].reshape(h, step)[:, :row_bytes]
    arr = np.ascontiguousarray(rows).view(dt).reshape(h, w, channels).astype(dtype)
    if channels == 1:
        image = arr[..., 0]
    else:
        code = {"rgb8": cv2.COLOR_RGB2GRAY, "bgr8": cv2.COLOR_BGR2GRAY, "rgba8": cv2.COLOR_RGBA2GRAY,
                "bgra8": cv2.COLOR_BGRA2GRAY}[enc]
        image = cv2.cvtColor(arr, code)
    image = to_u8(image)
    check_square(image, where)
    return image


def _pick_topic(connections: list, wanted: str | None, types: tuple[str, ...], what: str, bag: Path,
                required: bool) -> Any | None:
    topics = sorted({c.topic for c in connections if c.msgtype in types})
    if wanted is not None:
        match = [c for c in connections if c.topic == wanted]
        if not match:
            raise DataError(f"no topic {wanted!r} in the bag (its {what} topics: {topics or 'none'})", bag)
        if match[0].msgtype not in types:
            raise DataError(f"topic {wanted!r} is {match[0].msgtype}, expected {' or '.join(types)}", bag)
        return match
    if not topics:
        if required:
            all_topics = sorted({f"{c.topic} ({c.msgtype})" for c in connections})
            raise DataError(f"no {what} topic ({' or '.join(types)}) in the bag; topics: {all_topics}", bag)
        return None
    if len(topics) > 1:
        radar = [t for t in topics if "radar" in t.lower()]
        if len(radar) != 1:
            raise DataError(f"several {what} topics {topics}; choose one with dataset.{what}_topic", bag)
        topics = radar
    return [c for c in connections if c.topic == topics[0]]


class RosbagSequence:
    """Radar frames and GPS from a ROS1 or ROS2 bag, frames read lazily (see the module docstring)."""

    format_name = "rosbag"

    def __init__(self, path: str | Path, config: DatasetConfig | None = None):
        bag = bag_path_of(Path(path))
        if bag is None:
            raise DataError("not a ROS bag (a .bag file, or a ROS2 bag folder with metadata.yaml)", path)
        self.bag_path = bag
        side = _side_file(bag)
        settings, side_opts = settings_from_side_file(side, config, where=bag)
        radar_topic = (config.radar_topic if config is not None else None) or side_opts.get("radar_topic")
        gps_topic = (config.gps_topic if config is not None else None) or side_opts.get("gps_topic")
        stamp_source = STAMP_SOURCE

        reader, gps_conns = self._connect(radar_topic, gps_topic, bag)
        try:
            bag_t, rank, stamps, first_image, zero_header = self._scan_images(reader, stamp_source, bag)
            gps = self._read_gps(reader, gps_conns, stamp_source, bag) if gps_conns else None
        except FrameReadError:
            raise
        except Exception as exc:
            raise DataError(f"cannot read the bag: {exc}", bag) from None
        if not stamps:
            raise DataError(f"topic {self.radar_topic!r} has no messages", bag)
        if zero_header:
            log.warning("%s: %d radar messages have a zero header stamp; their bag time is used", bag, zero_header)
        if gps is None:
            log.warning("%s: no NavSatFix topic with a fix; the run has no GPS reference", bag)
        stamps_a = np.array(stamps, np.int64)
        order = check_sorted(stamps_a, bag, None, f"{self.radar_topic} stamps")
        n = limit_frames(config, len(order))
        order = order[:n]
        self._bag_t = np.array(bag_t, np.int64)[order]
        self._rank = np.array(rank, np.int64)[order]
        self.stamps_ns = stamps_a[order]

        size = first_image.shape[0]
        self.settings = RadarSettings(**{**settings, "image_size_px": size,
                                         "max_range_m": settings.get("max_range_m") or settings["resolution_m"] * size / 2})
        check_ranges(self.settings, side or bag, config, from_file=side is not None and "min_range_m" in settings)
        self.rotate_deg, self.flip_lr = side_opts["rotate_deg"], side_opts["flip_lr"]
        self.name = bag.stem if bag.is_file() else bag.name
        self.gps = gps
        self.ground_truth = None
        self.geodetic_origin = side_opts.get("geodetic_origin")
        check_gps_overlap(self.stamps_ns, gps, bag)
        self.metadata = {"bag": str(bag), "radar_topic": self.radar_topic,
                         "radar_msgtype": self._image_conns[0].msgtype, "stamp_source": stamp_source,
                         "gps_topic": gps_conns[0].topic if gps_conns else None,
                         "settings_file": str(side) if side else None,
                         "orientation": {"rotate_deg": self.rotate_deg, "flip_lr": self.flip_lr},
                         TIMING_STATED: side_opts.get(TIMING_STATED, [])}
        self.close()

    def _connect(self, radar_topic: str | None, gps_topic: str | None, bag: Path) -> tuple[Any, list]:
        """Open the bag and pick its radar topic (kept) and GPS topic: the reader and the GPS connections."""
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        self._typestore = get_typestore(Stores.ROS2_HUMBLE)
        self._reader_cls = AnyReader
        self._reader = None
        try:
            reader = self._open()
        except Exception as exc:  # rosbags raises its own error types for broken bags
            raise DataError(f"cannot open the bag: {exc}", bag) from None
        conns = list(reader.connections)
        self._image_conns = _pick_topic(conns, radar_topic, IMAGE_TYPES, "radar", bag, required=True)
        gps_conns = _pick_topic(conns, gps_topic, (GPS_TYPE,), "gps", bag, required=False)
        self.radar_topic = self._image_conns[0].topic
        return reader, gps_conns

    def _scan_images(self, reader, stamp_source: str, bag: Path) -> tuple[list[int], list[int], list[int],
                                                                        np.ndarray | None, int]:
        """One pass over the radar messages: each one's bag time, rank among the messages of the same bag
        time, and stamp (its header's, or the bag time when the header's is zero or ``stamp_source`` is
        'bag'); the first image (its size is the sequence's); how many headers were zero."""
        bag_t, rank, stamps = [], [], []
        first_image = None
        zero_header = 0
        last_t, same = None, 0
        for conn, t, raw in reader.messages(connections=self._image_conns):
            same = same + 1 if t == last_t else 0
            last_t = t
            stamp = t
            if stamp_source == "header":
                msg = reader.deserialize(raw, conn.msgtype)
                stamp = _stamp_ns(msg)
                if stamp == 0:
                    zero_header += 1
                    stamp = t
                if first_image is None:
                    first_image = image_msg_to_u8(msg, f"{bag}:{self.radar_topic}#0")
            elif first_image is None:
                first_image = image_msg_to_u8(reader.deserialize(raw, conn.msgtype), f"{bag}:{self.radar_topic}#0")
            bag_t.append(t)
            rank.append(same)
            stamps.append(stamp)
        return bag_t, rank, stamps, first_image, zero_header

    def _open(self):
        """The open reader (connections belong to their reader, so they are looked up again on reopening)."""
        if self._reader is None:
            self._reader = self._reader_cls([self.bag_path], default_typestore=self._typestore)
            self._reader.open()
            if hasattr(self, "radar_topic"):
                self._image_conns = [c for c in self._reader.connections if c.topic == self.radar_topic]
        return self._reader

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass

    @staticmethod
    def _read_gps(reader, conns: list, stamp_source: str, bag: Path) -> GpsTrack | None:
        stamps, lat, lon, alt, cov = [], [], [], [], []
        no_fix = 0
        for conn, t, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if msg.status.status < 0 or not (np.isfinite(msg.latitude) and np.isfinite(msg.longitude)):
                no_fix += 1
                continue
            stamp = _stamp_ns(msg) if stamp_source == "header" else t
            stamps.append(stamp if stamp else t)
            lat.append(msg.latitude)
            lon.append(msg.longitude)
            alt.append(msg.altitude)
            c = np.asarray(msg.position_covariance, float).reshape(3, 3)
            cov.append(c if msg.position_covariance_type > 0 else np.full((3, 3), np.nan))
        if no_fix:
            log.warning("%s: %d NavSatFix messages without a fix were dropped", bag, no_fix)
        if not stamps:
            return None
        cov_a = np.array(cov)
        return sorted_gps(np.array(stamps, np.int64), np.array(lat), np.array(lon), np.array(alt),
                          None if np.isnan(cov_a).all() else cov_a, f"{bag}:{conns[0].topic}", None)

    def __len__(self) -> int:
        return len(self.stamps_ns)

    def __getitem__(self, index: int) -> RadarFrame:
        index = frame_index(index, len(self))
        where = f"{self.bag_path}:{self.radar_topic}#{index}"
        t, rank = int(self._bag_t[index]), int(self._rank[index])
        reader = self._open()
        try:
            hits = [(c, raw) for c, _, raw in reader.messages(connections=self._image_conns, start=t, stop=t + 1)]
        except Exception as exc:
            raise FrameReadError(f"cannot read the message: {exc}", where) from None
        if rank >= len(hits):
            raise FrameReadError("message not found at its indexed time", where)
        conn, raw = hits[rank]
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as exc:
            raise FrameReadError(f"cannot deserialize the message: {exc}", where) from None
        image = frame_image(image_msg_to_u8(msg, where), self.settings, where, self.rotate_deg, self.flip_lr)
        return RadarFrame(int(self.stamps_ns[index]), image, self.settings, index)

    def __repr__(self) -> str:
        return f"RosbagSequence(name={self.name!r}, frames={len(self)}, topic={self.radar_topic!r})"
