"""The X-band radar model: one antenna turn seen from one pose, as a heading-up image.

Per frame, in the polar domain (rows = bearings clockwise from the bow, columns = range bins):

1. sample the static world raster (heights, textures) through the pose along the bearings that
   cross land (a coarse look at a dilated land mask finds them; open water needs no sampling),
   and splat the discrete targets (buoys, anchored and moving vessels) into the same grid;
2. shadowing: a cell returns only if its elevation angle seen from the antenna is not below the
   highest one met before it on that bearing (first hit of each bearing, back slopes and anything
   low behind an island stay dark);
3. echo power from the land's texture and slope (faces towards the radar are bright) and each
   target's reflectivity, with a per-scan fluctuation (a smooth random field over the echoes plus a
   Swerling draw per target) so shapes and sizes change from turn to turn;
4. the antenna's two-way beam pattern smears echoes in azimuth (wider in metres with range) and the
   pulse stretches them outward in range;
5. sea clutter (strong near the ship, falling off with range, strongest upwind, shadowed too),
   optional rain (with ``simulation.weather``: rain cells after Z-R with two-way attenuation, sea
   clutter after the NRL model with K-distributed wave patches), multipath ghosts and sidelobes; speckle correlated over a resolution cell
   (a few looks averaged); thermal noise;
6. a log receiver and a display threshold to 8 bits, the blind zone and everything beyond the
   maximum range set to 0, and the one ``polar_to_cartesian`` to the heading-up image.

Each azimuth row (spoke) has its own pose: the ship moves 15-20 m and may turn several degrees
during the 2.5 s turn, and a real radar sweeps each bearing from wherever the ship is at that moment.
``render_polar`` takes one pose per spoke (or one pose for the whole turn, an undistorted image), and
every sampler of the world (land raster, texture, targets, clutter, rain) works on per-cell world
coordinates built from the spoke's own origin and direction.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..radar.polar import polar_to_cartesian, range_mask
from ..types import RadarSettings
from .config import ClutterConfig, SensorConfig, WeatherConfig
from .weather import (WeatherState, grazing_angle_rad, rain_power, sea_clutter_power, two_way_transmission,
                      ward_k_shape)
from .world import RainCells, Targets, WorldRaster

DB_TO_LN = np.log(10.0) / 10.0
SPECKLE_BANK = 3
"""Pre-drawn speckle fields; each frame views one at a random azimuth shift (saves the draws)."""
NO_ECHO_DB = -60.0
SHADOW_TOLERANCE_DM = 5.0
"""Height (dm) a cell may lie below the line of sight and still return (ridges, raster noise)."""
COARSE = (4, 4)
"""Azimuth and range steps of the coarse polar grid of the smooth fields (texture, clutter, rain)."""
SPOKE_ITERATIONS = 2
"""Fixed-point rounds that find the spoke sweeping a target (the second changes nothing measurable)."""


@dataclass
class Footprints:
    """Sample points covering each target's hull, so that big vessels fill several cells."""

    x_m: np.ndarray
    y_m: np.ndarray
    target: np.ndarray
    """Index of the target each point belongs to."""


def footprints(targets: Targets, spacing_m: float) -> Footprints:
    """Points on a rounded-hull outline filled at ``spacing_m`` (at least one per target)."""
    xs, ys, ids = [], [], []
    for k in range(len(targets)):
        length, width = float(targets.length_m[k]), float(targets.width_m[k])
        u = np.arange(-length / 2.0, length / 2.0 + 1e-9, spacing_m) if length > spacing_m else np.zeros(1)
        v = np.arange(-width / 2.0, width / 2.0 + 1e-9, spacing_m) if width > spacing_m else np.zeros(1)
        uu, vv = np.meshgrid(u, v)
        keep = (2 * uu / max(length, 1e-6)) ** 4 + (2 * vv / max(width, 1e-6)) ** 2 <= 1.0 + 1e-9
        if not keep.any():
            keep[:] = False
            keep.flat[len(keep.flat) // 2] = True
        uu, vv = uu[keep], vv[keep]
        c, s = np.cos(targets.heading_rad[k]), np.sin(targets.heading_rad[k])
        xs.append(targets.x_m[k] + c * uu - s * vv)
        ys.append(targets.y_m[k] + s * uu + c * vv)
        ids.append(np.full(len(uu), k))
    if not xs:
        return Footprints(np.zeros(0), np.zeros(0), np.zeros(0, int))
    return Footprints(np.concatenate(xs), np.concatenate(ys), np.concatenate(ids))


@dataclass
class _Turn:
    """One turn's spokes: origins, world directions (bearing -> cos, sin) and the coarse grid's shape."""

    poses: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    cos_phi: np.ndarray
    sin_phi: np.ndarray
    coarse_shape: tuple[int, int]


@dataclass
class _TargetCells:
    """The polar cells the targets cover (flat indices, rows, columns), their heights (dm) and echoes (dB)."""

    cells: np.ndarray
    height: np.ndarray
    db: np.ndarray
    rows: np.ndarray
    cols: np.ndarray


@dataclass
class _Scene:
    """What the turn sees of the land: the bearings rendered in full (``rows``: their indices, or a slice
    of all), the land heights (dm) along them, the coarse texture and the target cells in those rows."""

    rows: slice | np.ndarray
    h_land: np.ndarray
    texture: np.ndarray
    local: np.ndarray


@dataclass
class _Sight:
    """Shadowing: the land cells and the sea cells seen in the busy rows, and the targets seen."""

    land_seen: np.ndarray
    sea_seen: np.ndarray
    targets_seen: np.ndarray


def _circular_gaussian_rows(sigma: float) -> np.ndarray:
    half = max(int(np.ceil(3.0 * sigma)), 1)
    x = np.arange(-half, half + 1, dtype=np.float32)
    return np.exp(-0.5 * (x / sigma) ** 2).astype(np.float32)


class RadarSensor:
    """Renders heading-up frames of a world; built once per simulation (caches maps and speckle)."""

    def __init__(self, sensor: SensorConfig, clutter: ClutterConfig, antenna_height_m: float = 12.0,
                 seed: int | np.random.SeedSequence = 0, weather: WeatherConfig | None = None):
        self.cfg, self.clutter = sensor, clutter
        self._weather_cfg = weather or WeatherConfig()
        self.antenna_height_m = float(antenna_height_m)
        self.n_az = sensor.n_azimuth
        self.n_r = sensor.n_range or max(16, int(round(sensor.max_range_m / sensor.resolution_m)))
        self.dr_m = sensor.max_range_m / self.n_r
        self.range_m = ((np.arange(self.n_r) + 0.5) * self.dr_m).astype(np.float32)
        self.bearing_rad = 2.0 * np.pi * np.arange(self.n_az) / self.n_az
        self.settings = RadarSettings(resolution_m=sensor.resolution_m, max_range_m=sensor.max_range_m,
                                      min_range_m=sensor.min_range_m, image_size_px=sensor.image_size_px,
                                      rotation_rpm=sensor.rotation_rpm, pulse_length_m=sensor.pulse_length_m,
                                      rotation_direction=sensor.rotation_direction,
                                      stamp_moment=sensor.stamp_moment,
                                      intra_scan_motion=sensor.intra_scan_motion)
        self.spoke_time_turns = self.settings.spoke_time_turns(self.bearing_rad)
        """(n_azimuth,) when each spoke is swept relative to the frame's stamp, in turns."""
        self.blind_bins = int(np.ceil(sensor.min_range_m / self.dr_m))
        self.look_down = (self.antenna_height_m / self.range_m).astype(np.float32)
        arc_m = sensor.max_range_m * 2.0 * np.pi / self.n_az
        self.coarse_az_step = max(1, int(50.0 / arc_m))  # coarse look: rays at most 50 m apart
        r_km = np.maximum(self.range_m, 1.0) / 1000.0
        self.range_gain_db = (-10.0 * sensor.range_loss_exponent * np.log10(r_km)).astype(np.float32)
        # two-way beam: the one-way -3 dB width becomes a Gaussian of sigma = width / sqrt(16 ln 2)
        bins_per_rad = self.n_az / (2.0 * np.pi)
        self.beam_sigma_bins = np.deg2rad(sensor.beam_width_deg) / np.sqrt(16.0 * np.log(2.0)) * bins_per_rad
        self.beam_kernel = _circular_gaussian_rows(self.beam_sigma_bins) if self.beam_sigma_bins > 0.3 else None
        self.pulse_bins = max(1, int(round(sensor.pulse_length_m / self.dr_m)))
        sea = clutter.sea_clutter_db_calm + clutter.sea_state * clutter.sea_clutter_db_per_state
        ratio = np.maximum(self.range_m, 200.0) / 200.0
        self.sea_profile = (np.exp(sea * DB_TO_LN) * ratio ** (-clutter.sea_clutter_falloff)).astype(np.float32)
        self.sea_profile[: self.blind_bins] = 0.0
        self.cart_mask = range_mask(sensor.image_size_px, sensor.resolution_m, sensor.min_range_m,
                                    sensor.max_range_m).astype(np.uint8)
        self._seed = seed
        self._speckle: np.ndarray | None = None

    # ------------------------------------------------------------------ speckle

    def _speckle_bank(self) -> np.ndarray:
        """(K, 2 n_az, n_r) mean-1 speckle fields, correlated over one resolution cell.

        Each look is the power of a complex Gaussian field smeared by the beam and the pulse (the
        coherent sum over a resolution cell); ``speckle_looks`` independent looks are averaged, as
        the pulses integrated over one beam dwell do (Gamma-distributed power).
        """
        if self._speckle is None:
            rng = np.random.default_rng(self._seed)
            looks = self.cfg.speckle_looks
            bank = np.zeros((SPECKLE_BANK, self.n_az, self.n_r), np.float32)
            for k in range(SPECKLE_BANK):
                for _ in range(looks):
                    re = self._smear(rng.standard_normal((self.n_az, self.n_r), dtype=np.float32), amplitude=True)
                    im = self._smear(rng.standard_normal((self.n_az, self.n_r), dtype=np.float32), amplitude=True)
                    bank[k] += re * re + im * im
                bank[k] /= bank[k].mean()
            self._speckle = np.concatenate([bank, bank], axis=1)
        return self._speckle

    def _speckle_view(self, rng: np.random.Generator) -> np.ndarray:
        bank = self._speckle_bank()
        k, shift = int(rng.integers(SPECKLE_BANK)), int(rng.integers(self.n_az))
        return bank[k, shift:shift + self.n_az]

    # ------------------------------------------------------------------ smear

    def _smear(self, power: np.ndarray, amplitude: bool = False) -> np.ndarray:
        """Beam (circular in azimuth) and pulse (outward in range) smear; peak-normalised kernels."""
        return self._beam_smear(self._pulse_smear(power, amplitude), amplitude)

    def _pulse_smear(self, power: np.ndarray, amplitude: bool = False) -> np.ndarray:
        """The pulse stretches each echo outward in range by ``pulse_length_m`` (rows independent)."""
        if self.pulse_bins <= 1 or power.shape[0] == 0:
            return power
        box = np.ones((1, self.pulse_bins), np.float32)
        if amplitude:
            box /= np.float32(np.sqrt(self.pulse_bins))
        return cv2.filter2D(power, cv2.CV_32F, box, anchor=(self.pulse_bins - 1, 0), borderType=cv2.BORDER_CONSTANT)

    def _beam_smear(self, power: np.ndarray, amplitude: bool = False) -> np.ndarray:
        """The two-way beam pattern smears echoes over neighbouring bearings (circularly)."""
        if self.beam_kernel is None:
            return power
        kern = np.sqrt(self.beam_kernel) if amplitude else self.beam_kernel
        half = len(kern) // 2
        padded = cv2.copyMakeBorder(power, half, half, 0, 0, cv2.BORDER_WRAP)
        out = cv2.filter2D(padded, cv2.CV_32F, kern.reshape(-1, 1), borderType=cv2.BORDER_CONSTANT)
        return np.ascontiguousarray(out[half:half + self.n_az])

    # ------------------------------------------------------------------ geometry

    def spoke_poses(self, pose: np.ndarray) -> np.ndarray:
        """(n_azimuth, 3) x, y, yaw of each spoke's origin: ``pose`` itself when it already is one pose per
        spoke, else the one pose (3,) repeated (the whole turn seen from one place)."""
        pose = np.asarray(pose, float)
        if pose.shape == (self.n_az, 3):
            return pose
        if pose.shape != (3,):
            raise ValueError(f"pose must be (3,) or ({self.n_az}, 3), got {pose.shape}")
        return np.broadcast_to(pose, (self.n_az, 3))

    def _world_angles(self, yaw_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """cos, sin of the ENU direction of every bearing (bearings run clockwise from the bow), each
        spoke turned by its own yaw."""
        phi = yaw_rad - self.bearing_rad
        return np.cos(phi).astype(np.float32), np.sin(phi).astype(np.float32)

    def _land_rows(self, raster: WorldRaster, x_m: np.ndarray, y_m: np.ndarray, cos_phi: np.ndarray,
                   sin_phi: np.ndarray) -> np.ndarray:
        """Bearings (rows) that may cross land, from a coarse look at the dilated land mask."""
        if raster.near_land is None:
            return np.arange(self.n_az)
        step = self.coarse_az_step
        c0, r0 = raster.to_cell(x_m[::step, None], y_m[::step, None])
        r_cells = self.range_m[::COARSE[1]] / np.float32(raster.cell_m)
        map_x = c0.astype(np.float32) + cos_phi[::step, None] * r_cells[None, :]
        map_y = r0.astype(np.float32) + sin_phi[::step, None] * r_cells[None, :]
        hit = cv2.remap(raster.near_land, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                        borderValue=0).max(axis=1) > 0
        coarse_rows = np.flatnonzero(hit) * step
        rows = (coarse_rows[:, None] + np.arange(-step, step + 1)[None, :]) % self.n_az
        return np.unique(rows)

    def _sample_raster(self, raster: WorldRaster, rows: np.ndarray, x_m: np.ndarray, y_m: np.ndarray,
                       cos_phi: np.ndarray, sin_phi: np.ndarray) -> np.ndarray:
        """Heights (dm, float32) along the bearings ``rows``, each sampled from its spoke's origin."""
        c0, r0 = raster.to_cell(x_m[rows, None], y_m[rows, None])
        r_cells = self.range_m / np.float32(raster.cell_m)
        map_x = c0.astype(np.float32) + cos_phi[rows, None] * r_cells[None, :]
        map_y = r0.astype(np.float32) + sin_phi[rows, None] * r_cells[None, :]
        height = cv2.remap(raster.height_dm, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                           borderValue=0)
        return height.astype(np.float32)

    def _sample_texture(self, raster: WorldRaster, x_m: np.ndarray, y_m: np.ndarray, cos_phi: np.ndarray,
                        sin_phi: np.ndarray) -> np.ndarray:
        """Land texture in dB on the coarse polar grid (it varies over tens of metres)."""
        a, r = COARSE
        c0, r0 = raster.to_cell(x_m[::a, None], y_m[::a, None])
        r_cells = self.range_m[::r] / np.float32(raster.cell_m)
        map_x = c0.astype(np.float32) + cos_phi[::a, None] * r_cells[None, :]
        map_y = r0.astype(np.float32) + sin_phi[::a, None] * r_cells[None, :]
        texture = cv2.remap(raster.texture, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                            borderValue=128)
        return texture.astype(np.float32) - np.float32(128.0)

    def spoke_of(self, x_m: np.ndarray, y_m: np.ndarray, poses: np.ndarray,
                 iterations: int = SPOKE_ITERATIONS) -> tuple[np.ndarray, np.ndarray]:
        """(spoke row, range in metres) at which world points are seen, each from the pose of the spoke
        that sweeps it (fixed point: the bearing from the middle spoke's pose picks a spoke, whose pose
        gives the bearing again; the spoke's pose moves centimetres from one spoke to the next)."""
        row = np.full(len(x_m), self.n_az // 2, np.int64)
        one_pose = bool(np.all(poses == poses[0]))
        for _ in range(1 if one_pose else iterations):
            dx, dy = x_m - poses[row, 0], y_m - poses[row, 1]
            bearing = (poses[row, 2] - np.arctan2(dy, dx)) % (2.0 * np.pi)
            row = np.rint(bearing * (self.n_az / (2.0 * np.pi))).astype(np.int64) % self.n_az
        return row, np.hypot(dx, dy)

    def _splat_targets(self, pts: Footprints, targets: Targets, poses: np.ndarray,
                       echo_db: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Flat polar cells hit by targets, with the highest height (dm) and strongest echo (dB) per cell."""
        if not len(pts.x_m):
            return np.zeros(0, np.int64), np.zeros(0, np.float32), np.zeros(0, np.float32)
        az, rng = self.spoke_of(pts.x_m, pts.y_m, poses)
        rb = np.floor(rng / self.dr_m).astype(np.int64)
        ok = rb < self.n_r
        flat = az[ok] * self.n_r + rb[ok]
        k = pts.target[ok]
        cells, inv = np.unique(flat, return_inverse=True)
        height = np.zeros(len(cells), np.float32)
        db = np.full(len(cells), NO_ECHO_DB, np.float32)
        np.maximum.at(height, inv, (targets.height_m[k] * 10.0).astype(np.float32))
        np.maximum.at(db, inv, echo_db[k].astype(np.float32))
        return cells, height, db

    # ------------------------------------------------------------------ render

    def render_polar(self, pose: np.ndarray, raster: WorldRaster | None, targets: Targets, pts: Footprints,
                     rng: np.random.Generator, rain: RainCells | None = None, weather: WeatherState | None = None,
                     components: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """One turn as a uint8 polar image (n_azimuth, n_range): ``pose`` is (x, y, yaw) of each spoke's
        origin (n_azimuth, 3), or one pose (3,) for the whole turn.

        ``weather``: rain cells and sea state of this turn (``simulation.weather``), sampled at each
        cell's world point seen from its own spoke's origin. ``components``, when given, receives the
        mean power (linear over the noise, before speckle) of the compact echoes (``echo``: land and
        targets) and of the clutter (``sea``, ``rain``) per polar cell.

        The steps of the module docstring, in order (each draws from ``rng`` in this order).
        """
        turn = self._turn(pose)
        hits = self._target_cells(targets, pts, turn, rng)
        scene = self._scene(raster, turn, hits)
        sight = self._shadowing(scene, hits)
        echo = self._ghosts(self._echo(rng, turn, scene, hits, sight))
        if components is not None:
            components["echo"] = echo.copy()
        power = self._clutter(echo, rng, turn, scene.rows, sight.sea_seen, rain, weather, components)
        return self._receiver(self._noise(power, rng))

    def _turn(self, pose: np.ndarray) -> _Turn:
        """The spokes' origins and directions of one turn, and the coarse grid's shape."""
        poses = self.spoke_poses(pose)
        cos_phi, sin_phi = self._world_angles(poses[:, 2])
        coarse_shape = (len(range(0, self.n_az, COARSE[0])), len(range(0, self.n_r, COARSE[1])))
        return _Turn(poses, poses[:, 0], poses[:, 1], cos_phi, sin_phi, coarse_shape)

    def _target_cells(self, targets: Targets, pts: Footprints, turn: _Turn, rng: np.random.Generator) -> _TargetCells:
        """The targets splatted into polar cells with this turn's echo fluctuation (Swerling: few
        scatterers fluctuate more)."""
        dof = np.where(targets.length_m > 10.0, 2.0, 1.0) if len(targets) else np.zeros(0)
        swerling = (rng.gamma(dof, 1.0 / np.maximum(dof, 1.0)) if self.cfg.fluctuation > 0
                    else np.ones(len(targets)))
        echo_db = targets.reflectivity_db + 10.0 * np.log10(np.maximum(swerling, 1e-6))
        cells, height, db = self._splat_targets(pts, targets, turn.poses, echo_db)
        return _TargetCells(cells, height, db, cells // self.n_r, cells % self.n_r)

    def _scene(self, raster: WorldRaster | None, turn: _Turn, hits: _TargetCells) -> _Scene:
        """Land heights along the bearings that cross land or a target (open water needs no
        shadowing), and the land texture on the coarse grid."""
        x_m, y_m, cos_phi, sin_phi = turn.x_m, turn.y_m, turn.cos_phi, turn.sin_phi
        land_rows = self._land_rows(raster, x_m, y_m, cos_phi, sin_phi) if raster is not None else np.zeros(0, int)
        busy = np.union1d(land_rows, hits.rows).astype(np.int64)
        if len(busy) > 0.6 * self.n_az:  # mostly land: whole arrays beat fancy indexing
            busy = np.arange(self.n_az)
        sel = slice(None) if len(busy) == self.n_az else busy
        if raster is not None and len(busy):
            h_land = self._sample_raster(raster, busy, x_m, y_m, cos_phi, sin_phi)
            texture = self._sample_texture(raster, x_m, y_m, cos_phi, sin_phi)
        else:
            h_land = np.zeros((len(busy), self.n_r), np.float32)
            texture = np.zeros(turn.coarse_shape, np.float32)
        local = np.searchsorted(busy, hits.rows) * self.n_r + hits.cols  # target cells in the busy rows
        return _Scene(sel, h_land, texture, local)

    def _shadowing(self, scene: _Scene, hits: _TargetCells) -> _Sight:
        """A cell is seen when its elevation angle reaches the highest one before it on its bearing;
        targets are shadowed by the land only (not by themselves or other targets)."""
        h_land, local = scene.h_land, scene.local
        inv_r = (np.float32(0.1) / self.range_m)[None, :]
        ha_dm = np.float32(10.0 * self.antenna_height_m)
        h_all = h_land.copy()
        h_all.reshape(-1)[local] = np.maximum(h_all.reshape(-1)[local], hits.height)
        tan = h_all - ha_dm
        tan *= inv_r
        prev = np.empty_like(tan)
        prev[:, :1] = -np.inf
        np.maximum.accumulate(tan[:, :-1], axis=1, out=prev[:, 1:])
        tan += np.float32(SHADOW_TOLERANCE_DM) * inv_r  # a few dm of tolerance: no speckled ridge shadows
        seen = tan >= prev
        land = h_land > 0
        sea_seen = seen & ~land
        tgt_seen = np.zeros(len(hits.cells), bool)
        if len(hits.cells):
            t_rows = np.unique(local // self.n_r)
            t_land = (h_land[t_rows] - ha_dm) * inv_r
            p_land = np.empty_like(t_land)
            p_land[:, 0] = -np.inf
            np.maximum.accumulate(t_land[:, :-1], axis=1, out=p_land[:, 1:])
            row_of = np.searchsorted(t_rows, local // self.n_r)
            tgt_seen = (hits.height - ha_dm) * inv_r[0, hits.cols] >= p_land[row_of, hits.cols]
            sea_seen.reshape(-1)[local] = False
        return _Sight(seen & land, sea_seen, tgt_seen)

    def _echo(self, rng: np.random.Generator, turn: _Turn, scene: _Scene, hits: _TargetCells,
              sight: _Sight) -> np.ndarray:
        """Echo power of the land (texture, faces towards the radar) and the targets, fluctuating from
        turn to turn, smeared by the pulse in range and by the beam in azimuth."""
        cfg = self.cfg
        db_coarse = scene.texture + np.float32(cfg.land_reflectivity_db)
        fluct = self._fluctuation_field(rng, turn.coarse_shape) if cfg.fluctuation > 0 else None
        if fluct is not None:
            db_coarse += fluct
        db = cv2.resize(db_coarse, (self.n_r, self.n_az), interpolation=cv2.INTER_LINEAR)
        db += self.range_gain_db[None, :]
        db_busy = db[scene.rows]
        db_busy *= np.float32(DB_TO_LN)
        signal_busy = cv2.exp(db_busy)
        signal_busy *= self._facing(scene.h_land, sight.land_seen)
        if len(hits.cells):
            t_db = hits.db + self.range_gain_db[hits.cols]
            if fluct is not None:  # the same smooth fluctuation field as the land around them
                t_db += fluct[hits.rows // COARSE[0], hits.cols // COARSE[1]]
            t_sig = np.where(sight.targets_seen, np.exp(t_db * DB_TO_LN), 0.0).astype(np.float32)
            flat = signal_busy.reshape(-1)
            flat[scene.local] = np.maximum(flat[scene.local], t_sig)
        signal_busy = self._pulse_smear(signal_busy)  # range smear only where there are echoes
        if isinstance(scene.rows, slice):
            signal = signal_busy
        else:
            signal = np.zeros((self.n_az, self.n_r), np.float32)
            signal[scene.rows] = signal_busy
        return self._beam_smear(signal)

    def _facing(self, h_land: np.ndarray, land_seen: np.ndarray) -> np.ndarray:
        """Backscatter ~ sin(grazing angle): the local slope plus the look-down angle (flat land is
        dim), zero where the land is not seen."""
        facing = np.empty_like(h_land)
        facing[:, :2] = 0.0
        np.subtract(h_land[:, 2:], h_land[:, :-2], out=facing[:, 2:])  # slope over two bins
        facing *= np.float32(0.1 / (2.0 * self.dr_m))  # heights in dm
        facing += self.look_down[None, :]
        np.clip(facing, 0.02, 1.0, out=facing)
        facing *= land_seen
        return facing

    def _ghosts(self, echo: np.ndarray) -> np.ndarray:
        """Multipath ghosts (a second trip via the own ship, at twice the range) and sidelobe leaks
        (strong echoes at every bearing), added to ``echo`` in place."""
        clutter = self.clutter
        if clutter.multipath_db is not None:
            ghost = np.repeat(echo[:, : (self.n_r + 1) // 2], 2, axis=1)[:, : self.n_r]
            ghost *= np.float32(10.0 ** (-clutter.multipath_db / 10.0))
            ghost[:, : 2 * self.blind_bins] = 0.0
            echo += ghost
        if clutter.sidelobe_db is not None:
            leak = echo.max(axis=0) * np.float32(10.0 ** (-clutter.sidelobe_db / 10.0))
            echo += leak[None, :]
        return echo

    def _clutter(self, echo: np.ndarray, rng: np.random.Generator, turn: _Turn, rows: slice | np.ndarray,
                 sea_seen: np.ndarray, rain: RainCells | None, weather: WeatherState | None,
                 components: dict[str, np.ndarray] | None) -> np.ndarray:
        """Sea clutter (where the sea is seen) and rain added to the echoes, then the two-way rain
        attenuation of everything behind the rain; ``echo`` becomes the total power."""
        power = echo
        if self.clutter.sea_state > 0 or (weather is not None and weather.sea_state is not None):
            sea = self._sea_clutter(rng, turn.cos_phi, turn.sin_phi, turn.coarse_shape, turn.x_m, turn.y_m, weather)
            sea[rows] *= sea_seen
            power += sea
            if components is not None:
                components["sea"] = sea
        rain_power, transmission = self._rain(rain, *self.coarse_cell_xy(turn.x_m, turn.y_m, turn.cos_phi,
                                                                         turn.sin_phi), turn.coarse_shape, weather)
        if rain_power is not None:
            power += rain_power
            if components is not None:
                components["rain"] = rain_power
        if transmission is not None:
            power *= transmission
            if components is not None:
                for part in components.values():
                    part *= transmission
        return power

    def _noise(self, power: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Speckle (correlated over a resolution cell) and thermal noise, in place."""
        noise = np.float32(10.0 ** (self.cfg.noise_floor_db / 10.0))
        if self.cfg.speckle:
            power *= self._speckle_view(rng)
            power += noise * self._speckle_view(rng)
        else:
            power += noise
        return power

    def _receiver(self, power: np.ndarray) -> np.ndarray:
        """Log receiver: dB over the display threshold -> 0..255 over ``display_range_db`` (saturating),
        the blind zone 0."""
        cfg = self.cfg
        level = cv2.log(power)
        level -= np.float32(cfg.display_threshold_db * DB_TO_LN)
        cv2.threshold(level, 0.0, 0.0, cv2.THRESH_TOZERO, dst=level)
        polar = cv2.convertScaleAbs(level, alpha=255.0 / (cfg.display_range_db * DB_TO_LN))
        polar[:, : self.blind_bins] = 0
        return polar

    def to_cartesian(self, polar: np.ndarray) -> np.ndarray:
        """Polar uint8 turn -> heading-up Cartesian image, zero in the blind zone and beyond max range."""
        cfg = self.cfg
        cart = polar_to_cartesian(polar, cfg.resolution_m, cfg.image_size_px, cfg.max_range_m)
        np.multiply(cart, self.cart_mask, out=cart)
        return cart

    def render(self, pose: np.ndarray, raster: WorldRaster | None, targets: Targets, rng: np.random.Generator,
               pts: Footprints | None = None, rain: RainCells | None = None, weather: WeatherState | None = None,
               components: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """One heading-up Cartesian frame (uint8) seen from ``pose``: (x, y, yaw) for the whole turn, or one
        per spoke (n_azimuth, 3) (see ``render_polar``)."""
        if pts is None:
            pts = footprints(targets, self.footprint_spacing_m)
        return self.to_cartesian(self.render_polar(pose, raster, targets, pts, rng, rain, weather, components))

    @property
    def footprint_spacing_m(self) -> float:
        return float(min(self.dr_m, 3.0) * 0.8)

    # ------------------------------------------------------------------ clutter

    def _fluctuation_field(self, rng: np.random.Generator, coarse_shape: tuple[int, int]) -> np.ndarray:
        """Per-turn echo fluctuation in dB on the coarse polar grid, correlated over ~fluctuation_scale_m."""
        step_r = max(1, int(round(self.cfg.fluctuation_scale_m / (self.dr_m * COARSE[1]))))
        g = rng.standard_normal((coarse_shape[0], coarse_shape[1] // step_r + 2)).astype(np.float32)
        g = cv2.resize(g, (coarse_shape[1], coarse_shape[0]), interpolation=cv2.INTER_LINEAR)
        return g * np.float32(1.6 * self.cfg.fluctuation / DB_TO_LN)

    def _sea_clutter(self, rng: np.random.Generator, cos_phi: np.ndarray, sin_phi: np.ndarray,
                     coarse_shape: tuple[int, int], x_m: np.ndarray | float = 0.0, y_m: np.ndarray | float = 0.0,
                     weather: WeatherState | None = None) -> np.ndarray:
        """Mean sea clutter power per cell: range profile x wind direction x texture.

        Without a weather sea state: ``ClutterConfig``'s range power law and a slow K-like texture
        drawn per turn. With one: the NRL level of that sea state over grazing angle and a
        K-distributed texture on the moving wave crests (``simulation.weather``), sampled at the coarse
        cells' world points; ``x_m``, ``y_m``: each spoke's origin (n_azimuth,) or one origin.
        """
        c = self.clutter
        a, r = COARSE
        up = np.deg2rad(c.upwind_deg)  # compass direction the wind comes from -> ENU unit vector
        direction = 1.0 + 0.6 * (cos_phi[::a] * np.sin(up) + sin_phi[::a] * np.cos(up))
        if weather is not None and weather.sea_state is not None:
            rr = self.range_m[::r]
            profile = sea_clutter_power(rr, weather.sea_state, self.antenna_height_m, self.range_gain_db[::r], c)
            profile[rr < self.cfg.min_range_m] = 0.0
            base = direction[:, None].astype(np.float32) * profile[None, :]
            xs, ys = self.coarse_cell_xy(x_m, y_m, cos_phi, sin_phi)
            area = rr * np.deg2rad(max(self.cfg.beam_width_deg, 0.1)) * max(self.cfg.pulse_length_m, self.dr_m)
            aspect = np.arctan2(sin_phi[::a], cos_phi[::a])[:, None] - weather.toward_rad
            nu = ward_k_shape(grazing_angle_rad(rr, self.antenna_height_m)[None, :], area[None, :], aspect)
            base *= weather.sea_texture(xs, ys, nu)
            return cv2.resize(base, (self.n_r, self.n_az), interpolation=cv2.INTER_LINEAR)
        base = direction[:, None].astype(np.float32) * self.sea_profile[None, ::r]
        if c.clutter_texture > 0:
            g = rng.standard_normal(coarse_shape).astype(np.float32) * np.float32(c.clutter_texture)
            base *= cv2.exp(g - np.float32(0.5 * c.clutter_texture ** 2))
        return cv2.resize(base, (self.n_r, self.n_az), interpolation=cv2.INTER_LINEAR)

    def coarse_cell_xy(self, x_m: np.ndarray, y_m: np.ndarray, cos_phi: np.ndarray,
                       sin_phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World x, y (ENU metres) of every cell of the coarse polar grid, each from its spoke's origin
        (``x_m``, ``y_m``: (n_azimuth,) per spoke, or one scalar origin for the whole turn)."""
        a, r = COARSE
        rr = self.range_m[::r]
        x_m = np.broadcast_to(np.asarray(x_m, np.float64), cos_phi.shape)
        y_m = np.broadcast_to(np.asarray(y_m, np.float64), sin_phi.shape)
        return x_m[::a, None] + cos_phi[::a, None] * rr[None, :], y_m[::a, None] + sin_phi[::a, None] * rr[None, :]

    def _rain(self, rain: RainCells | None, xs: np.ndarray, ys: np.ndarray, coarse_shape: tuple[int, int],
              weather: WeatherState | None = None) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Diffuse rain returns (not shadowed: rain fills the air above the islands too) and the two-way
        transmission through the rain (None where there is no weather rain), at the coarse cells' world
        points ``xs``, ``ys`` (``coarse_cell_xy``: each from its spoke's origin).

        ``rain``: the session's rain blobs of ``ClutterConfig.rain_cells`` (no attenuation);
        ``weather``: rain cells after radar physics (``simulation.weather``).
        """
        r = COARSE[1]
        acc, transmission = None, None
        if (rain is not None and len(rain)) or (weather is not None and weather.raining):
            acc = np.zeros(coarse_shape, np.float32)
        if rain is not None and len(rain):
            for (cx, cy), rad, p_db in zip(rain.center_m, rain.radius_m, rain.power_db):
                d2 = (xs - cx) ** 2 + (ys - cy) ** 2
                acc += (10.0 ** (p_db / 10.0) * np.exp(-0.5 * d2 / rad ** 2)).astype(np.float32)
        if weather is not None and weather.raining:
            rate = weather.rain_rate(xs, ys)
            rate[:, self.range_m[::r] < self.cfg.min_range_m] = 0.0
            acc += rain_power(rate, self.range_m[::r][None, :], self.range_gain_db[::r][None, :], self.cfg,
                              self._weather_cfg)
            transmission = cv2.resize(two_way_transmission(rate, self.dr_m * r), (self.n_r, self.n_az),
                                      interpolation=cv2.INTER_LINEAR)
        if acc is None:
            return None, None
        return cv2.resize(acc, (self.n_r, self.n_az), interpolation=cv2.INTER_LINEAR), transmission
