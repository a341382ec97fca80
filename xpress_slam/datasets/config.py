"""Config of dataset reading: format choice, overrides of the radar settings, per-format options.

Every field that says "unverified" describes a layout detail we could not check against real files;
the default is our best reading of the dataset's documentation and tools, and a YAML file can change
it (``dataset: {pohang: {gps_columns: {lat: 3}}}``) without touching the code.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..config_base import Section

StampUnit = Literal["auto", "ns", "us", "ms", "s"]


class PohangGpsColumns(Section):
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


class PohangConfig(Section):
    """Pohang Canal dataset (Chung et al., IJRR 2023) specifics."""

    resolution_m: float = Field(0.81, gt=0, description="Metres per pixel (unverified; from a third-party comment).")
    max_range_m: float | None = Field(None, gt=0, description="None = half the image width times the resolution.")
    gps_columns: PohangGpsColumns = Field(default_factory=PohangGpsColumns,
                                          description="Columns of navigation/gps.txt (unverified).")
    baseline_columns: list[str] = Field(
        ["t", "x", "y", "z", "qx", "qy", "qz", "qw"],
        description="Meaning of the 8 values of navigation/baseline.txt (unverified).")
    baseline_max_rms_m: float = Field(
        10.0, gt=0, description="baseline.txt is ground truth only if a rigid fit to GPS leaves less RMS.")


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
    stamp_tolerance_ms: float = Field(
        100.0, ge=0, description="A listed stamp and an image file name this close in time are one frame.")
    """MOANA's data_stamp.csv against the image file names; a turn of the antenna takes 1.5 s or more."""
    rotate_deg: Literal[0, 90, 180, 270] | None = Field(
        None, description="Rotate every image clockwise on load (native orientation not heading-up).")
    flip_lr: bool | None = Field(None, description="Mirror every image left-right on load (after rotate_deg).")
    moana_type: Literal["auto", "island", "port"] = Field(
        "auto", description="MOANA: Island (3.25 m/px) or Port (2.44 m/px); auto: from the folder name.")
    stamp_unit: StampUnit = Field(
        "auto", description="Unit of plain-folder stamps (file names, timestamps.csv without a unit header).")
    radar_topic: str | None = Field(None, description="Bag topic of the radar images; None: the only image topic.")
    gps_topic: str | None = Field(None, description="Bag topic of sensor_msgs/NavSatFix; None: the only one.")
    stamp_source: Literal["header", "bag"] = Field(
        "header", description="Bag message time: header.stamp (sensor time) or the recording time.")
    pohang: PohangConfig = Field(default_factory=PohangConfig, description="Pohang Canal dataset specifics.")
