"""The simulated world: islands, coast, piers, a canal, buoys, anchored and moving vessels.

The static part (shorelines, heights, buoys, moored boats) comes from the world seed only; the
session part (which anchored vessels lie where, the vessels under way, rain) from the session seed,
so sessions in one world see the same islands and differently placed anchored vessels at the same
density. Geometry is in metres in the local ENU frame; heights in metres above the sea.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from .config import CanalSpec, ClutterConfig, IslandSpec, WorldConfig

log = logging.getLogger(__name__)

NEAR_LAND_M = 60.0
"""Dilation of the land mask used to find the bearings that cross land from a coarse look."""

STRUCTURE_TEXTURE_DB = 8.0
"""Piers, quays and buildings are corner reflectors: brighter than natural land."""


@dataclass
class LandPolygon:
    """A piece of land or a structure: outline (N, 2) in metres, its height profile and texture."""

    outline_m: np.ndarray
    peak_height_m: float
    slope_scale_m: float
    """Distance from the shore over which the ground rises to its peak (0: a flat-topped structure)."""
    texture_db: float = 0.0
    kind: str = "island"


@dataclass
class Targets:
    """Discrete echoes (buoys, vessels): one row per target."""

    x_m: np.ndarray
    y_m: np.ndarray
    length_m: np.ndarray
    width_m: np.ndarray
    heading_rad: np.ndarray
    """Yaw of the hull's long axis, ENU (counter-clockwise from east)."""
    height_m: np.ndarray
    reflectivity_db: np.ndarray
    kind: list[str] = field(default_factory=list)

    @classmethod
    def empty(cls) -> "Targets":
        z = np.zeros(0)
        return cls(z, z, z, z, z, z, z, [])

    def __len__(self) -> int:
        return len(self.x_m)

    @property
    def xy(self) -> np.ndarray:
        return np.stack([self.x_m, self.y_m], axis=-1)

    @staticmethod
    def concat(parts: list["Targets"]) -> "Targets":
        parts = [p for p in parts if len(p)]
        if not parts:
            return Targets.empty()
        cols = ("x_m", "y_m", "length_m", "width_m", "heading_rad", "height_m", "reflectivity_db")
        out = {c: np.concatenate([getattr(p, c) for p in parts]) for c in cols}
        return Targets(**out, kind=sum((p.kind for p in parts), []))


@dataclass
class MovingVessels:
    """Vessels under way, each on its own closed elliptical track at constant speed."""

    center_m: np.ndarray
    """(N, 2) track centres."""
    semi_axes_m: np.ndarray
    """(N, 2)."""
    orientation_rad: np.ndarray
    phase0_rad: np.ndarray
    angular_rate_rad_s: np.ndarray
    """Signed: positive is counter-clockwise."""
    length_m: np.ndarray
    width_m: np.ndarray
    height_m: np.ndarray
    reflectivity_db: np.ndarray

    def __len__(self) -> int:
        return len(self.center_m)

    def at(self, t_s: float) -> Targets:
        """Where the vessels are t_s seconds after the first frame."""
        n = len(self)
        if n == 0:
            return Targets.empty()
        phase = self.phase0_rad + self.angular_rate_rad_s * t_s
        a, b = self.semi_axes_m[:, 0], self.semi_axes_m[:, 1]
        c, s = np.cos(self.orientation_rad), np.sin(self.orientation_rad)
        lx, ly = a * np.cos(phase), b * np.sin(phase)
        tx, ty = -a * np.sin(phase) * np.sign(self.angular_rate_rad_s), b * np.cos(phase) * np.sign(
            self.angular_rate_rad_s)
        x = self.center_m[:, 0] + c * lx - s * ly
        y = self.center_m[:, 1] + s * lx + c * ly
        heading = np.arctan2(s * tx + c * ty, c * tx - s * ty)
        return Targets(x, y, self.length_m, self.width_m, heading, self.height_m, self.reflectivity_db,
                       ["moving"] * n)


@dataclass
class RainCells:
    """Rain showers: Gaussian blobs of diffuse return (per session)."""

    center_m: np.ndarray
    radius_m: np.ndarray
    power_db: np.ndarray

    def __len__(self) -> int:
        return len(self.center_m)


@dataclass
class StaticWorld:
    """What stays between sessions: land (as polygons) and static point-like targets."""

    land: list[LandPolygon]
    static_targets: Targets
    extent_m: tuple[float, float, float, float]


@dataclass
class Session:
    """What one session (one seed) adds to the static world."""

    anchored: Targets
    moving: MovingVessels
    rain: RainCells


@dataclass
class WorldRaster:
    """The static world rasterised once: height (decimetres, uint16) and texture (dB + 128, uint8).

    Cell (row i, column j) has its centre at ``(xmin + (j + 0.5) * cell_m, ymin + (i + 0.5) * cell_m)``.
    """

    height_dm: np.ndarray
    texture: np.ndarray
    xmin_m: float
    ymin_m: float
    cell_m: float
    near_land: np.ndarray | None = None
    """uint8 mask of cells within ``NEAR_LAND_M`` of land: lets the radar skip open-water bearings."""

    @property
    def shape(self) -> tuple[int, int]:
        return self.height_dm.shape

    def to_cell(self, x_m: np.ndarray, y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World metres -> continuous (col, row) for cv2.remap (pixel centres at integers)."""
        return (x_m - self.xmin_m) / self.cell_m - 0.5, (y_m - self.ymin_m) / self.cell_m - 0.5

    def height_at(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """Height in metres at world points (nearest cell; 0 outside the raster)."""
        col, row = self.to_cell(np.asarray(x_m, float), np.asarray(y_m, float))
        col, row = np.rint(col).astype(int), np.rint(row).astype(int)
        inside = (row >= 0) & (row < self.shape[0]) & (col >= 0) & (col < self.shape[1])
        out = np.zeros(np.shape(col))
        out[inside] = self.height_dm[row[inside], col[inside]] * 0.1
        return out


# --------------------------------------------------------------------------- shapes


def _smooth_periodic_noise(rng: np.random.Generator, n: int, n_harmonics: int = 8) -> np.ndarray:
    """A smooth periodic signal of n samples, unit std, energy falling as 1/f."""
    t = 2.0 * np.pi * np.arange(n) / n
    out = np.zeros(n)
    for k in range(1, n_harmonics + 1):
        out += rng.normal() / k * np.cos(k * t + rng.uniform(0, 2 * np.pi))
    return out / (out.std() + 1e-12)


def island_outline(spec: IslandSpec, rng: np.random.Generator, n_vertices: int = 160) -> np.ndarray:
    """A noise-perturbed star-shaped polygon around ``spec.center_m``."""
    theta = 2.0 * np.pi * np.arange(n_vertices) / n_vertices
    radius = spec.radius_m * np.clip(1.0 + spec.roughness * _smooth_periodic_noise(rng, n_vertices), 0.25, None)
    # fine wiggles: headlands and coves
    radius *= 1.0 + 0.12 * spec.roughness * _smooth_periodic_noise(rng, n_vertices, 24)
    e = np.sqrt(spec.elongation)
    x, y = radius * np.cos(theta) * e, radius * np.sin(theta) / e
    a = np.deg2rad(spec.orientation_deg)
    c, s = np.cos(a), np.sin(a)
    return np.stack([spec.center_m[0] + c * x - s * y, spec.center_m[1] + s * x + c * y], axis=-1)


def _rectangle(start: np.ndarray, end: np.ndarray, width_m: float) -> np.ndarray:
    d = np.asarray(end, float) - np.asarray(start, float)
    n = np.array([-d[1], d[0]]) / (np.hypot(*d) + 1e-12) * width_m / 2.0
    return np.array([start + n, end + n, end - n, start - n])


def canal_centerline(spec: CanalSpec, step_m: float = 20.0) -> np.ndarray:
    """(N, 2) points along the canal's winding axis."""
    s = np.arange(0.0, spec.length_m + step_m, step_m)
    h = np.deg2rad(spec.heading_deg)
    d = np.array([np.sin(h), np.cos(h)])  # compass heading -> ENU direction
    nrm = np.array([-d[1], d[0]])
    off = spec.meander_amplitude_m * np.sin(2.0 * np.pi * s / spec.meander_wavelength_m)
    return np.asarray(spec.start_m) + s[:, None] * d + off[:, None] * nrm


def _offset_curve(center: np.ndarray, offset_m: float) -> np.ndarray:
    t = np.gradient(center, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    nrm = np.stack([-t[:, 1], t[:, 0]], axis=1)
    return center + offset_m * nrm


def _canal_world(spec: CanalSpec, rng: np.random.Generator) -> tuple[list[LandPolygon], Targets]:
    """Two banks along a winding axis; quays, buildings, moored boats and posts at a fixed spacing."""
    center = canal_centerline(spec)
    land: list[LandPolygon] = []
    half = spec.width_m / 2.0
    for side in (+1.0, -1.0):
        shore = _offset_curve(center, side * half)
        back = _offset_curve(center, side * (half + 1000.0))
        land.append(LandPolygon(np.concatenate([shore, back[::-1]]), spec.bank_height_m, 60.0, 0.0, "bank"))
    targets = []
    tangent = np.gradient(center, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
    step = np.hypot(*(center[1] - center[0]))
    every = max(1, int(round(spec.structure_spacing_m / step)))
    for k, i in enumerate(range(every // 2, len(center), every)):
        for side in (+1.0, -1.0):
            p, t, nrm = center[i], tangent[i], normal[i] * side
            # quay jutting 25 m into the channel, then a warehouse behind the shore
            quay0 = p + nrm * (half + 5.0)
            land.append(LandPolygon(_rectangle(quay0, p + nrm * (half - 25.0), 14.0), 4.0, 0.0,
                                    STRUCTURE_TEXTURE_DB, "quay"))
            depth = rng.uniform(30.0, 60.0)
            b0 = p + nrm * (half + 30.0)
            land.append(LandPolygon(_rectangle(b0, b0 + nrm * depth, rng.uniform(40.0, 90.0)),
                                    rng.uniform(15.0, 35.0), 0.0, STRUCTURE_TEXTURE_DB, "building"))
            # a moored boat alongside every other quay, a post at the channel edge at every one
            if (k + (side > 0)) % 2 == 0:
                bp = p + nrm * (half - 12.0) + t * 30.0
                targets.append((bp[0], bp[1], rng.uniform(15.0, 35.0), 6.0, np.arctan2(t[1], t[0]), 6.0, 18.0,
                                "moored"))
            post = p + nrm * (half - 40.0) + t * (spec.structure_spacing_m / 2.0)
            targets.append((post[0], post[1], 2.0, 2.0, 0.0, 5.0, 22.0, "post"))
    return land, _targets_from_rows(targets)


VESSEL_DB_AT_100M = 14.0
"""Echo of a 100 m steel hull per cell, dB over the noise floor at 1 km; grows with the hull's size."""


def _vessel_db(length_m, rng: np.random.Generator):
    length_m = np.asarray(length_m, float)
    return VESSEL_DB_AT_100M + 10.0 * np.log10(length_m / 100.0) + rng.normal(0.0, 2.0, length_m.shape)


def _targets_from_rows(rows: list[tuple]) -> Targets:
    if not rows:
        return Targets.empty()
    cols = list(zip(*rows))
    return Targets(*(np.asarray(c, float) for c in cols[:7]), kind=list(cols[7]))


def build_static_world(cfg: WorldConfig) -> StaticWorld:
    """Land polygons and static targets, from the world seed alone."""
    root = np.random.SeedSequence([cfg.seed, 17])
    streams = root.spawn(4 + len(cfg.islands))
    land: list[LandPolygon] = []
    for spec, ss in zip(cfg.islands, streams[4:]):
        rng = np.random.default_rng(ss)
        land.append(LandPolygon(island_outline(spec, rng), spec.peak_height_m, 0.45 * spec.radius_m, 0.0, "island"))
    xmin, ymin, xmax, ymax = cfg.extent_m
    if cfg.coast_y_m is not None:
        rng = np.random.default_rng(streams[0])
        x = np.arange(xmin - 500.0, xmax + 500.0, 40.0)
        wiggle = _smooth_periodic_noise(rng, len(x), 30) * 250.0
        shore = np.stack([x, cfg.coast_y_m + wiggle], axis=-1)
        top = np.array([[xmax + 500.0, ymax + 3000.0], [xmin - 500.0, ymax + 3000.0]])
        land.append(LandPolygon(np.concatenate([shore, top]), cfg.coast_height_m, 600.0, 0.0, "coast"))
    for pier in cfg.piers:
        land.append(LandPolygon(_rectangle(np.array(pier.start_m), np.array(pier.end_m), pier.width_m),
                                pier.height_m, 0.0, STRUCTURE_TEXTURE_DB, "pier"))
    targets = []
    if cfg.canal is not None:
        canal_land, canal_targets = _canal_world(cfg.canal, np.random.default_rng(streams[1]))
        land += canal_land
        targets.append(canal_targets)
    rng = np.random.default_rng(streams[2])
    buoys = []
    tries = 0
    while len(buoys) < cfg.n_buoys and tries < 100 * max(cfg.n_buoys, 1):
        tries += 1
        p = rng.uniform([xmin, ymin], [xmax, ymax])
        if not _on_land(land, p[None])[0]:
            buoys.append((p[0], p[1], 2.5, 2.5, 0.0, cfg.buoy_height_m, 20.0, "buoy"))
    targets.append(_targets_from_rows(buoys))
    return StaticWorld(land, Targets.concat(targets), cfg.extent_m)


def _on_land(land: list[LandPolygon], points: np.ndarray) -> np.ndarray:
    """Whether each (N, 2) point lies inside any land polygon."""
    inside = np.zeros(len(points), bool)
    for poly in land:
        contour = poly.outline_m.astype(np.float32).reshape(-1, 1, 2)
        lo, hi = poly.outline_m.min(0), poly.outline_m.max(0)
        cand = np.flatnonzero(~inside & np.all((points >= lo) & (points <= hi), axis=1))
        for i in cand:
            if cv2.pointPolygonTest(contour, (float(points[i, 0]), float(points[i, 1])), False) >= 0:
                inside[i] = True
    return inside


# --------------------------------------------------------------------------- sessions


def draw_session(cfg: WorldConfig, clutter: ClutterConfig, static: StaticWorld, rng: np.random.Generator,
                 area_m: tuple[float, float, float, float]) -> Session:
    """Anchored vessels in every anchorage (same density, new places), vessels under way, rain.

    ``area_m`` (xmin, ymin, xmax, ymax) is where the own ship sails; vessels under way and rain
    cells are put where the radar can see them.
    """
    rows = []
    for zone in cfg.anchorages:
        n = int(rng.integers(int(np.floor(0.85 * zone.n_vessels)), int(np.ceil(1.15 * zone.n_vessels)) + 1))
        # vessels at anchor swing to the same wind and current, give or take
        swing = rng.uniform(0, 2 * np.pi)
        placed: list[np.ndarray] = []
        tries = 0
        while len(placed) < n and tries < 200 * max(n, 1):
            tries += 1
            r = zone.radius_m * np.sqrt(rng.uniform())
            a = rng.uniform(0, 2 * np.pi)
            p = np.array(zone.center_m) + r * np.array([np.cos(a), np.sin(a)])
            length = rng.uniform(*zone.length_m)
            if any(np.hypot(*(p - q[:2])) < 0.6 * (length + q[2]) for q in placed):
                continue  # swinging room
            if _on_land(static.land, p[None])[0]:
                continue
            placed.append(np.array([p[0], p[1], length]))
            rows.append((p[0], p[1], length, length * rng.uniform(0.14, 0.18), swing + rng.normal(0, 0.25),
                         rng.uniform(12.0, 35.0), _vessel_db(length, rng), "anchored"))
    anchored = _targets_from_rows(rows)

    xmin, ymin, xmax, ymax = area_m
    n = cfg.n_moving_vessels
    centers = rng.uniform([xmin, ymin], [xmax, ymax], size=(n, 2))
    semi = rng.uniform(600.0, 2500.0, size=(n, 2))
    speed = rng.uniform(3.0, 9.0, size=n)
    mean_radius = semi.mean(axis=1)
    moving = MovingVessels(centers, semi, rng.uniform(0, np.pi, n), rng.uniform(0, 2 * np.pi, n),
                           speed / mean_radius * rng.choice([-1.0, 1.0], n), rng.uniform(15.0, 90.0, n),
                           rng.uniform(5.0, 14.0, n), rng.uniform(6.0, 20.0, n), np.zeros(n))
    moving.width_m = moving.length_m * rng.uniform(0.15, 0.2, n)
    moving.reflectivity_db = _vessel_db(moving.length_m, rng)

    k = clutter.rain_cells
    rain = RainCells(rng.uniform([xmin, ymin], [xmax, ymax], size=(k, 2)), rng.uniform(*clutter.rain_radius_m, k),
                     clutter.rain_db + rng.normal(0.0, 2.0, k))
    return Session(anchored, moving, rain)


# --------------------------------------------------------------------------- raster


def _smooth_field(rng: np.random.Generator, shape: tuple[int, int], scale_cells: float) -> np.ndarray:
    """Unit-std smooth Gaussian random field of ``shape`` with a correlation of ~scale_cells."""
    coarse = (max(2, int(np.ceil(shape[0] / scale_cells)) + 1), max(2, int(np.ceil(shape[1] / scale_cells)) + 1))
    g = rng.standard_normal(coarse).astype(np.float32)
    f = cv2.resize(g, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)
    return f / (f.std() + 1e-6)


def rasterize(static: StaticWorld, region_m: tuple[float, float, float, float], cell_m: float,
              seed: int, max_cells: int = 40_000_000) -> WorldRaster:
    """Rasterise the land inside ``region_m`` once: heights rise from the shore, textures vary."""
    xmin, ymin, xmax, ymax = region_m
    while ((xmax - xmin) / cell_m) * ((ymax - ymin) / cell_m) > max_cells:
        cell_m *= 1.25
    w, h = int(np.ceil((xmax - xmin) / cell_m)), int(np.ceil((ymax - ymin) / cell_m))
    height = np.zeros((h, w), np.float32)
    texture = np.zeros((h, w), np.float32)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 99]))
    shift = 4
    for poly in static.land:
        cols = (poly.outline_m[:, 0] - xmin) / cell_m - 0.5
        rows = (poly.outline_m[:, 1] - ymin) / cell_m - 0.5
        c0, c1 = int(max(np.floor(cols.min()) - 2, 0)), int(min(np.ceil(cols.max()) + 3, w))
        r0, r1 = int(max(np.floor(rows.min()) - 2, 0)), int(min(np.ceil(rows.max()) + 3, h))
        if c1 <= c0 or r1 <= r0:
            continue
        mask = np.zeros((r1 - r0, c1 - c0), np.uint8)
        pts = np.stack([cols - c0, rows - r0], axis=-1) * (1 << shift)
        cv2.fillPoly(mask, [np.round(pts).astype(np.int32).reshape(-1, 1, 2)], 1, lineType=cv2.LINE_8, shift=shift)
        if not mask.any():
            continue
        if poly.slope_scale_m > 0:
            dist_m = cv2.distanceTransform(mask, cv2.DIST_L2, 5) * cell_m
            rough = 1.0 + 0.3 * _smooth_field(rng, mask.shape, max(poly.slope_scale_m / cell_m / 2.0, 2.0))
            shore_m = min(3.0, poly.peak_height_m)
            hp = shore_m + (poly.peak_height_m - shore_m) * (1.0 - np.exp(-dist_m / poly.slope_scale_m)) * rough
            hp = np.clip(hp, shore_m, None)
        else:
            hp = np.full(mask.shape, poly.peak_height_m, np.float32)
        tex = poly.texture_db + 4.0 * _smooth_field(rng, mask.shape, max(60.0 / cell_m, 2.0))
        sub_h, sub_t = height[r0:r1, c0:c1], texture[r0:r1, c0:c1]
        on = (mask > 0) & (hp > sub_h)
        sub_h[on] = hp[on]
        sub_t[on] = tex[on]
    height_dm = np.clip(np.rint(height * 10.0), 0, 65535).astype(np.uint16)
    texture_u8 = np.clip(np.rint(texture + 128.0), 0, 255).astype(np.uint8)
    radius = max(1, int(np.ceil(NEAR_LAND_M / cell_m)))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    near = cv2.dilate((height_dm > 0).astype(np.uint8), kernel)
    return WorldRaster(height_dm, texture_u8, xmin, ymin, cell_m, near)


@lru_cache(maxsize=2)
def cached_raster(world_json: str, region_m: tuple[float, float, float, float]) -> tuple[StaticWorld, WorldRaster]:
    """Static world and raster for a world config (as JSON) and region, kept between calls."""
    cfg = WorldConfig.model_validate_json(world_json)
    static = build_static_world(cfg)
    raster = rasterize(static, region_m, cfg.raster_cell_m, cfg.seed, cfg.max_raster_cells)
    log.debug("world raster %s cells of %.2f m", raster.shape, raster.cell_m)
    return static, raster
