"""The data model: radar frames, GPS tracks, planar trajectories and the sequence protocol.

Image convention (one for every reader, the simulator and every algorithm):

* A Cartesian radar frame is a square 8-bit image, the own ship at the centre pixel
  ``(cx, cy) = ((W - 1) / 2, (H - 1) / 2)`` (continuous pixel coordinates, pixel centres at integers).
* **Heading-up**: the bow points to the top of the image (row 0), starboard to the right (last
  column). Row index grows towards the stern, column index towards starboard.
* The vessel frame is x forward (bow), y to port, z up. A pixel (row r, column c) is at
  ``x = (cy - r) * resolution_m`` and ``y = (cx - c) * resolution_m``.
* Polar images are (azimuth, range): row i is the bearing ``i * 360 / n_azimuth`` degrees measured
  clockwise from the bow (radar bearings), column j the range bin ``j`` of ``range_resolution_m``.

Reading an image mirrored silently mirrors the trajectory, so readers that meet another convention
convert to this one on load (see ``DatasetConfig.rotate_deg`` and ``flip_lr``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .geometry import se2, se2_params, se2_to_se3, wrap_angle

TWO_PI = 2.0 * np.pi
ROTATION_DIRECTIONS = ("clockwise", "counterclockwise")
STAMP_MOMENTS = {"start": 0.0, "middle": 0.5, "end": 1.0}
"""Fraction of the antenna turn at which a frame's stamp lies."""
TIMING_FIELDS = ("intra_scan_motion", "rotation_direction", "stamp_moment")
"""The ``RadarSettings`` fields of the sensor's timing: stated by a dataset's files or the config, or else
found from the data at the start of a run (``odometry.timing``)."""
TIMING_STATED = "timing_stated"
"""``Sequence.metadata`` key: the ``TIMING_FIELDS`` the dataset's own files state (the others are assumed)."""


@dataclass(frozen=True)
class RadarSettings:
    """What a reader knows about the radar that made the images."""

    resolution_m: float = 3.25
    """Metres per pixel of the Cartesian image."""
    max_range_m: float = 3328.0
    min_range_m: float = 75.0
    """Blind zone: nothing inside this range is a real echo."""
    image_size_px: int = 2048
    rotation_rpm: float = 24.0
    """Antenna speed; one frame per turn (24 rpm: 2.5 s per image)."""
    inverted: bool = False
    """True when echoes are dark on a bright background (Pohang Canal)."""
    pulse_length_m: float | None = None
    """c tau / 2: how far the pulse stretches each echo outward in range; None = unknown."""
    rotation_direction: str = "clockwise"
    """Sense of the antenna's turn seen from above: 'clockwise' or 'counterclockwise'. Each turn starts
    at the bow (bearing 0), so the spoke at bearing b is swept a fraction of the turn after it."""
    stamp_moment: str = "middle"
    """Which moment of the turn the frame's stamp names: 'start', 'middle' or 'end'."""
    intra_scan_motion: bool = True
    """True when each spoke was seen from where the ship was when the antenna swept it (every real radar);
    False for images rendered from one pose per turn (the simulator with ``intra_scan_motion`` off)."""

    def __post_init__(self) -> None:
        if self.rotation_direction not in ROTATION_DIRECTIONS:
            raise ValueError(f"rotation_direction must be one of {ROTATION_DIRECTIONS}, "
                             f"got {self.rotation_direction!r}")
        if self.stamp_moment not in STAMP_MOMENTS:
            raise ValueError(f"stamp_moment must be one of {tuple(STAMP_MOMENTS)}, got {self.stamp_moment!r}")

    @property
    def rotation_period_s(self) -> float:
        """Seconds per antenna turn."""
        return 60.0 / self.rotation_rpm

    def spoke_time_turns(self, bearing_rad: np.ndarray | float) -> np.ndarray:
        """When the spoke at ``bearing_rad`` (clockwise from the bow) is swept, relative to the frame's
        stamp, in turns: [0, 1) for a start stamp, [-0.5, 0.5) for middle, [-1, 0) for end."""
        fraction = (np.asarray(bearing_rad, float) % TWO_PI) / TWO_PI
        if self.rotation_direction == "counterclockwise":
            fraction = (1.0 - fraction) % 1.0
        return fraction - STAMP_MOMENTS[self.stamp_moment]


@dataclass
class RadarFrame:
    """One antenna turn as a heading-up Cartesian image (see the module docstring)."""

    stamp_ns: int
    image: np.ndarray
    """(H, W) uint8, echoes bright (readers undo inverted polarity only when asked to)."""
    settings: RadarSettings
    index: int = -1

    @property
    def resolution_m(self) -> float:
        return self.settings.resolution_m

    @property
    def stamp_s(self) -> float:
        return self.stamp_ns * 1e-9


def pixel_to_vessel(rows: np.ndarray, cols: np.ndarray, settings: RadarSettings,
                    image_size_px: int | None = None) -> np.ndarray:
    """Pixel coordinates -> (N, 2) points in metres in the vessel frame (x bow, y port)."""
    size = settings.image_size_px if image_size_px is None else image_size_px
    c = (size - 1) / 2.0
    x = (c - np.asarray(rows, float)) * settings.resolution_m
    y = (c - np.asarray(cols, float)) * settings.resolution_m
    return np.stack([x, y], axis=-1)


def vessel_to_pixel(points: np.ndarray, settings: RadarSettings,
                    image_size_px: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) vessel-frame points in metres -> continuous (rows, cols)."""
    size = settings.image_size_px if image_size_px is None else image_size_px
    c = (size - 1) / 2.0
    points = np.asarray(points, float)
    rows = c - points[..., 0] / settings.resolution_m
    cols = c - points[..., 1] / settings.resolution_m
    return rows, cols


@dataclass
class GpsTrack:
    """GNSS fixes: time in ns, WGS84 latitude/longitude in degrees, optional altitude and covariance."""

    stamps_ns: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray | None = None
    covariance: np.ndarray | None = None
    """(N, 3, 3) position covariance in m^2 where the source gives one."""
    source: str | None = None
    """The file the fixes were read from (to name a rejected fix), when known."""
    lines: np.ndarray | None = None
    """(N,) each fix's line in ``source``, when known."""

    def __post_init__(self) -> None:
        self.stamps_ns = np.asarray(self.stamps_ns, dtype=np.int64)
        self.lat_deg = np.asarray(self.lat_deg, dtype=float)
        self.lon_deg = np.asarray(self.lon_deg, dtype=float)
        n = len(self.stamps_ns)
        if self.lat_deg.shape != (n,) or self.lon_deg.shape != (n,):
            raise ValueError("GpsTrack: stamps, lat and lon must have the same length")

    def __len__(self) -> int:
        return len(self.stamps_ns)


@dataclass
class Trajectory:
    """A planar trajectory: one pose (x, y, yaw) per timestamp, in metres and radians."""

    stamps_ns: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    frame: str = "world"
    """Free-form name of the frame the poses are in (e.g. 'odom', 'enu')."""

    def __post_init__(self) -> None:
        self.stamps_ns = np.asarray(self.stamps_ns, dtype=np.int64)
        self.x = np.asarray(self.x, dtype=float)
        self.y = np.asarray(self.y, dtype=float)
        self.yaw = np.asarray(self.yaw, dtype=float)
        n = len(self.stamps_ns)
        if not (self.x.shape == self.y.shape == self.yaw.shape == (n,)):
            raise ValueError("Trajectory: stamps, x, y and yaw must have the same length")

    def __len__(self) -> int:
        return len(self.stamps_ns)

    @classmethod
    def from_matrices(cls, stamps_ns: np.ndarray, poses: np.ndarray, frame: str = "world") -> "Trajectory":
        """From (N, 3, 3) SE(2) or (N, 4, 4) SE(3) matrices."""
        p = se2_params(np.asarray(poses, float).reshape((-1,) + np.asarray(poses).shape[-2:]))
        return cls(stamps_ns, p[:, 0], p[:, 1], p[:, 2], frame=frame)

    @classmethod
    def empty(cls, frame: str = "world") -> "Trajectory":
        return cls(np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0), frame=frame)

    @property
    def xy(self) -> np.ndarray:
        return np.stack([self.x, self.y], axis=-1)

    @property
    def params(self) -> np.ndarray:
        """(N, 3) array of x, y, yaw."""
        return np.stack([self.x, self.y, self.yaw], axis=-1)

    def se2(self) -> np.ndarray:
        """(N, 3, 3) SE(2) matrices."""
        return se2(self.x, self.y, self.yaw)

    def se3(self) -> np.ndarray:
        """(N, 4, 4) SE(3) matrices with z = 0."""
        return se2_to_se3(self.se2())

    def path_length_m(self) -> np.ndarray:
        """Cumulative distance travelled at each pose, starting at 0."""
        if len(self) == 0:
            return np.zeros(0)
        steps = np.hypot(np.diff(self.x), np.diff(self.y))
        return np.concatenate([[0.0], np.cumsum(steps)])

    def subset(self, index: np.ndarray | slice) -> "Trajectory":
        return Trajectory(self.stamps_ns[index], self.x[index], self.y[index], self.yaw[index], self.frame)

    def transformed(self, m: np.ndarray) -> "Trajectory":
        """Every pose pre-multiplied by the SE(2) matrix m (a change of world frame)."""
        return Trajectory.from_matrices(self.stamps_ns, np.asarray(m) @ self.se2(), self.frame)

    def interpolate(self, stamps_ns: np.ndarray) -> "Trajectory":
        """Linear interpolation of position and (unwrapped) yaw at the given stamps inside the span."""
        t = np.asarray(stamps_ns, dtype=np.int64)
        base = self.stamps_ns[0] if len(self) else 0
        ts, tq = (self.stamps_ns - base).astype(float), (t - base).astype(float)
        yaw = np.interp(tq, ts, np.unwrap(self.yaw))
        return Trajectory(t, np.interp(tq, ts, self.x), np.interp(tq, ts, self.y), wrap_angle(yaw), self.frame)


@runtime_checkable
class Sequence(Protocol):
    """What every dataset reader gives: frames by index, their stamps, GPS and metadata.

    ``__getitem__`` raises ``FrameReadError`` for an unreadable frame; callers that run over a whole
    sequence skip it and count it, so frames never shift against their timestamps.
    """

    name: str
    settings: RadarSettings
    stamps_ns: np.ndarray
    gps: GpsTrack | None
    ground_truth: Trajectory | None
    """True poses in the local ENU frame of ``geodetic_origin`` where known (simulator), else None."""
    geodetic_origin: tuple[float, float] | None
    """(lat, lon) of the local metric frame's origin, where the data defines one."""
    metadata: dict[str, Any]

    def __len__(self) -> int: ...

    def __getitem__(self, index: int) -> RadarFrame: ...


def frame_index(index: int, n_frames: int) -> int:
    """A ``Sequence`` index in [0, n_frames): negative ones count from the end; IndexError outside."""
    if not -n_frames <= index < n_frames:
        raise IndexError(index)
    return index % n_frames


@dataclass
class SequenceInfo:
    """A summary of a sequence for ``xpress-slam info`` and the logs."""

    name: str
    format: str
    n_frames: int
    duration_s: float
    frame_rate_hz: float
    image_size_px: int
    resolution_m: float
    max_range_m: float
    n_gps: int
    gps_coverage: float
    gps_max_gap_s: float
    extra: dict[str, Any] = field(default_factory=dict)
