"""Config of dataset reading: format choice, overrides of the radar settings, per-format options.

The fields are what a user must be able to state about a sensor or a recording; each format's layout
details (file columns, stamp matching) are constants of its reader (``datasets.pohang.LAYOUT``,
``datasets.moana.STAMP_TOLERANCE_MS``, ``datasets.rosbag.STAMP_SOURCE``).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..config_base import Section

StampUnit = Literal["auto", "ns", "us", "ms", "s"]


class DatasetConfig(Section):
    """How a dataset folder is read. ``None`` means: take it from the data (or the format's default)."""

    format: str = Field("auto", description="Reader name (moana, pohang, rosbag, folder), or 'auto' to detect it.")
    resolution_m: float | None = Field(None, gt=0, description="Metres per pixel of the Cartesian image.")
    max_range_m: float | None = Field(None, gt=0, description="Farthest range of the radar (MOANA: 3328 m).")
    min_range_m: float | None = Field(None, ge=0, description="Blind zone radius.")
    pulse_length_m: float | None = Field(None, ge=0, description="c tau / 2 of the pulse; the point extraction "
                                         "corrects half of it.")
    """How far echoes stretch outward (``points.range_offset_m``)."""
    inverted: bool | None = Field(None, description="Echoes dark on a bright background (Pohang default: true).")
    rotation_rpm: float | None = Field(None, gt=0, description="Antenna turns per minute (one image per turn).")
    """Each point's time within the turn follows from it (deskew)."""
    rotation_direction: Literal["clockwise", "counterclockwise"] | None = Field(
        None, description="Sense of the antenna's turn seen from above (each turn starts at the bow).")
    stamp_moment: Literal["start", "middle", "end"] | None = Field(
        None, description="Which moment of the antenna's turn an image's stamp names.")
    intra_scan_motion: bool | None = Field(
        None, description="Spokes seen from where the ship was when swept (false: compensated images).")
    timing: Literal["auto", "assumed"] = Field(
        "auto", description="Timing not stated: found from the first turns (auto) or the reader's guess.")
    """``auto``: intra-scan motion, rotation sense and stamp moment are found from the first turns of a run
    (``odometry.timing``) unless stated; ``assumed``: the reader's defaults are used as they are."""
    max_frames: int | None = Field(None, gt=0, description="Read only the first N frames.")
    rotate_deg: Literal[0, 90, 180, 270] | None = Field(
        None, description="Rotate every image clockwise on load (native orientation not heading-up).")
    flip_lr: bool | None = Field(None, description="Mirror every image left-right on load (after rotate_deg).")
    moana_type: Literal["auto", "island", "port"] = Field(
        "auto", description="MOANA: Island (3.25 m/px) or Port (2.44 m/px); auto: from the folder name.")
    stamp_unit: StampUnit = Field(
        "auto", description="Unit of plain-folder stamps (file names, timestamps.csv without a unit header).")
    radar_topic: str | None = Field(None, description="Bag topic of the radar images; None: the only image topic.")
    gps_topic: str | None = Field(None, description="Bag topic of sensor_msgs/NavSatFix; None: the only one.")
