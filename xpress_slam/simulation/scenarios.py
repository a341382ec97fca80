"""Scenario presets after the paper's routes (MOANA Island sequences, Pohang Canal).

``single_island``, ``twins_island``, ``complex_island`` and ``island_expedition`` (and the short
``demo`` and ``small_loop``) are parts of ONE archipelago (``ARCHIPELAGO``, world seed 2023, off
Busan): they differ in route and session, so anchored vessels are re-drawn between them while the
islands stay put - the inter-session setting. ``canal`` is its own world: a narrow channel with
repeated quays, strong multipath and sidelobes.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..config_base import deep_merge
from ..errors import ConfigError
from ..types import Trajectory
from .config import (AnchorageSpec, CanalSpec, ClutterConfig, GpsConfig, IslandSpec, PierSpec, RainCellSpec,
                     RouteConfig, SeaStateStep, SensorConfig, SimulationConfig, WeatherConfig, WorldConfig)
from .route import default_frame_count, route_stats, simulate_motion
from .world import canal_centerline

ARCHIPELAGO = WorldConfig(
    seed=2023,
    origin_lat_deg=34.99,
    origin_lon_deg=129.10,
    islands=[
        # "single": one clear island with a rock off its north-east side
        IslandSpec(center_m=(0.0, 0.0), radius_m=380.0, roughness=0.3, peak_height_m=75.0),
        IslandSpec(center_m=(1000.0, 750.0), radius_m=60.0, roughness=0.2, peak_height_m=15.0),
        # "twins": two small, low islands in open water
        IslandSpec(center_m=(7200.0, -600.0), radius_m=230.0, roughness=0.25, peak_height_m=45.0),
        IslandSpec(center_m=(7800.0, -250.0), radius_m=200.0, roughness=0.25, peak_height_m=40.0),
        # "complex": a cluster of islands with channels between them
        IslandSpec(center_m=(0.0, 4600.0), radius_m=400.0, roughness=0.35, elongation=1.6, orientation_deg=30.0,
                   peak_height_m=90.0),
        IslandSpec(center_m=(1400.0, 5200.0), radius_m=300.0, roughness=0.3, peak_height_m=60.0),
        IslandSpec(center_m=(2700.0, 4500.0), radius_m=280.0, roughness=0.3, elongation=1.8, orientation_deg=-20.0,
                   peak_height_m=70.0),
        IslandSpec(center_m=(1000.0, 6400.0), radius_m=250.0, roughness=0.3, peak_height_m=50.0),
        IslandSpec(center_m=(2800.0, 6000.0), radius_m=200.0, roughness=0.3, peak_height_m=35.0),
        IslandSpec(center_m=(-1200.0, 5600.0), radius_m=220.0, roughness=0.3, peak_height_m=40.0),
    ],
    anchorages=[
        AnchorageSpec(center_m=(-1200.0, -1900.0), radius_m=500.0, n_vessels=12),
        AnchorageSpec(center_m=(4300.0, 3200.0), radius_m=700.0, n_vessels=22),
        AnchorageSpec(center_m=(9000.0, -2300.0), radius_m=500.0, n_vessels=6),
    ],
    piers=[PierSpec(start_m=(150.0, -250.0), end_m=(330.0, -520.0)),
           PierSpec(start_m=(1500.0, 9500.0), end_m=(1500.0, 8400.0), width_m=20.0),
           PierSpec(start_m=(-200.0, 4300.0), end_m=(-420.0, 3950.0))],
    coast_y_m=9000.0,
    n_buoys=30,
    n_moving_vessels=5,
    extent_m=(-5000.0, -6000.0, 12000.0, 12000.0),
)


def _ellipse(center: tuple[float, float], a: float, b: float, n: int = 16, orientation_deg: float = 0.0,
             clockwise: bool = False) -> list[tuple[float, float]]:
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    if clockwise:
        t = -t
    o = np.deg2rad(orientation_deg)
    x, y = a * np.cos(t), b * np.sin(t)
    return [(float(center[0] + np.cos(o) * xi - np.sin(o) * yi), float(center[1] + np.sin(o) * xi + np.cos(o) * yi))
            for xi, yi in zip(x, y)]


COMPLEX_LAP = [(800.0, 3600.0), (2000.0, 3700.0), (3500.0, 4000.0), (3600.0, 5300.0),
               (2000.0, 5900.0), (1800.0, 4200.0),  # down the middle channel ...
               (-600.0, 3800.0), (-1500.0, 4400.0), (-300.0, 5800.0), (100.0, 7200.0), (1900.0, 6900.0),
               (2100.0, 5900.0), (1900.0, 4200.0)]  # ... and down it again: a figure of eight

# Off-centre and elongated round the single island (centre (0, 0)): the distance to the island centre
# ranges over about -43 % .. +41 % of its mean (>= 190 m from every shore, the pier and the rock). A circle
# concentric with a near-round island would be degenerate: every place looks the same up to a rotation
# and the island's shore slides along itself, so along-track motion is unobservable from it.
SINGLE_LAP = _ellipse((200.0, -100.0), 900.0, 650.0, orientation_deg=25.0)
TWINS_LAP = _ellipse((7500.0, -425.0), 800.0, 550.0, orientation_deg=30.0)


def _arc(lap: list[tuple[float, float]], first: int, last: int) -> list[tuple[float, float]]:
    """Waypoints ``first`` .. ``last`` (inclusive) of a closed lap, going round past its end if needed."""
    n = len(lap)
    return [lap[i % n] for i in range(first, last + 1 if last >= first else last + n + 1)]


# One lap through the places of the three island routes, re-sailing a long stretch of each (in the
# same direction as there), joined by passages across open water that keep clear of the anchorages:
EXPEDITION = (_arc(SINGLE_LAP, 4, 14)  # single_island: from its north-west point anticlockwise round the west
              # and south (11 of its 16 waypoints, 5/8 of its loop)
              + [(2500.0, -1300.0), (5000.0, -1400.0)]  # east along the south of the archipelago
              + _arc(TWINS_LAP, 8, 18)  # twins_island: 5/8 of its ellipse, round the south and east
              + [(5200.0, 1900.0), (3400.0, 2600.0)]  # north-west, west of the big anchorage
              + _arc(COMPLEX_LAP, 2, 6)  # complex_island: its east side, the first pass down the middle
              # channel and west along the south of the cluster
              + [(-600.0, 2200.0)])  # south, back to single_island's north-west point

# Out west-south-west from the single island's south-west shore until land is out of the radar's reach
# (its far end is 3.8 km from the island's centre; the anchorage south-west of the island stays ~1 km off
# the track), a tight turn, and back 300-700 m south-east of the outbound track.
DEMO_HAIRPIN = [(-300.0, -600.0), (-2700.0, -2000.0), (-2900.0, -2500.0), (-600.0, -1200.0)]

CANAL = CanalSpec(start_m=(0.0, -3000.0), length_m=6000.0, heading_deg=0.0, width_m=220.0)


def _canal_route(spec: CanalSpec, s0_m: float, s1_m: float, offset_m: float = 40.0) -> list[tuple[float, float]]:
    """Up the channel on its starboard side, turn, and back on the other side."""
    c = canal_centerline(spec, step_m=200.0)
    s = np.arange(len(c)) * 200.0
    c = c[(s >= s0_m) & (s <= s1_m)]
    t = np.gradient(c, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    n = np.stack([t[:, 1], -t[:, 0]], axis=1)  # starboard of the heading
    out = c + offset_m * n
    back = (c - offset_m * n)[::-1]
    return [tuple(map(float, p)) for p in np.concatenate([out, back])]


def _island(name: str, description: str, route: RouteConfig, salt: int, n_frames: int | None = None,
            sensor: SensorConfig | None = None, clutter: ClutterConfig | None = None) -> SimulationConfig:
    return SimulationConfig(name=name, description=description, n_frames=n_frames, session_salt=salt,
                            world=ARCHIPELAGO, route=route, sensor=sensor or SensorConfig(),
                            clutter=clutter or ClutterConfig(), gps=GpsConfig())


SMALL_LAP = _ellipse((0.0, -950.0), 230.0, 130.0)
SMALL_SENSOR = SensorConfig(image_size_px=512, resolution_m=6.5, max_range_m=1664.0, n_azimuth=1024)

SCENARIOS: dict[str, SimulationConfig] = {
    "single_island": _island(
        "single_island", "Clear radar, two laps of an off-centre loop round one island (MOANA Single Island).",
        RouteConfig(waypoints_m=SINGLE_LAP, repeat=2, speed_mps=7.5, corner_radius_m=100.0),
        salt=1, clutter=ClutterConfig(sea_state=1.5)),
    "twins_island": _island(
        "twins_island", "Noisy, open water, two small islands, few static echoes (MOANA Twins Island).",
        RouteConfig(waypoints_m=TWINS_LAP, repeat=2,
                    speed_mps=7.0, corner_radius_m=100.0),
        salt=2, sensor=SensorConfig(fluctuation=0.9),
        clutter=ClutterConfig(sea_state=4.0, rain_cells=2, clutter_texture=1.3)),
    "complex_island": _island(
        "complex_island", "A long route with many loops through an island cluster, mixed clutter "
                          "(MOANA Complex Island).",
        RouteConfig(waypoints_m=COMPLEX_LAP, repeat=2, speed_mps=7.5, corner_radius_m=200.0),
        salt=3, n_frames=1400, clutter=ClutterConfig(sea_state=3.0, rain_cells=1)),
    "island_expedition": _island(
        "island_expedition", "One long lap re-sailing stretches of all three island routes (single's loop, "
                             "twins' ellipse, complex's figure of eight), anchored vessels re-drawn (MOANA Island "
                             "Expedition, inter-session).",
        RouteConfig(waypoints_m=EXPEDITION, repeat=1, speed_mps=7.5, corner_radius_m=100.0,
                    start_stamp_ns=1_693_548_000_000_000_000),
        salt=4, clutter=ClutterConfig(sea_state=2.0)),
    "canal": SimulationConfig(
        name="canal", description="A narrow winding channel, quays and moored boats repeating, multipath "
                                  "(Pohang Canal).",
        session_salt=5,
        world=WorldConfig(seed=77, origin_lat_deg=36.01, origin_lon_deg=129.38, canal=CANAL, n_buoys=0,
                          n_moving_vessels=0, extent_m=(-4000.0, -5000.0, 4000.0, 5000.0), raster_cell_m=2.0),
        route=RouteConfig(waypoints_m=_canal_route(CANAL, 800.0, 4400.0), repeat=1, speed_mps=5.0,
                          corner_radius_m=40.0, cross_track_sigma_m=8.0, yaw_jitter_deg=1.0,
                          start_stamp_ns=1_635_000_000_000_000_000),
        sensor=SensorConfig(resolution_m=0.8125, max_range_m=832.0, min_range_m=20.0, pulse_length_m=8.0,
                            land_reflectivity_db=10.0),
        clutter=ClutterConfig(sea_state=1.0, multipath_db=10.0, sidelobe_db=40.0),
        gps=GpsConfig(white_sigma_m=1.2, walk_sigma_m=2.5, dropouts_per_hour=3.0)),
    "demo": _island(
        "demo", "Loop closure in under a minute (full 2048 px frames): a hairpin from the single island's "
                "south-west out to open water 3.8 km off the island, beyond the radar's sight of land (buoys and "
                "vessels only: the radar odometry drifts there), and back on a track 300-700 m off the outbound "
                "one; the far revisits close the loops that bring the drift back.",
        RouteConfig(waypoints_m=DEMO_HAIRPIN, repeat=2, speed_mps=8.0, corner_radius_m=150.0,
                    cross_track_sigma_m=10.0),
        salt=6, n_frames=330, clutter=ClutterConfig(sea_state=1.5)),
    "small_loop": _island(
        "small_loop", "Tiny test sequence: 80 frames of 512 px, about 1.4 laps by the single island.",
        RouteConfig(waypoints_m=SMALL_LAP, repeat=2, speed_mps=8.0, corner_radius_m=30.0, cross_track_sigma_m=10.0),
        salt=7, n_frames=80, sensor=SMALL_SENSOR,
        clutter=ClutterConfig(sea_state=1.5)),
}


def _weather_variant(base: str, suffix: str, description: str, weather: WeatherConfig) -> SimulationConfig:
    """A clear preset sailed again (same route, world and session) in weather."""
    cfg = SCENARIOS[base]
    return cfg.model_copy(update={"name": f"{base}_{suffix}", "description": description, "weather": weather})


# Weather presets: the same sessions as their clear presets (same seed -> same route, vessels, GPS);
# the wind comes from the north-east (ClutterConfig.upwind_deg = 45), so showers drift south-west
# at 6 m/s, across the route and out of view. Rates: 16 mm/h is heavy rain, 25 mm/h a shower core.
# single_island: lap 1 is frames 0-246 (0-615 s), lap 2 frames 246-530.
SINGLE_RAIN = [RainCellSpec(center_m=(2200.0, 2000.0), radius_m=700.0, rain_rate_mmph=20.0, end_s=600.0)]
SINGLE_ROUGH = [SeaStateStep(from_s=0.0, sea_state=1.5), SeaStateStep(from_s=615.0, sea_state=3.0)]
# complex_island: the first pass down the middle channel is at frames ~360-420, the second at ~900-1000,
# lap 2 starts at frame 1057 (2642 s).
COMPLEX_RAIN = [RainCellSpec(center_m=(4800.0, 6500.0), radius_m=800.0, rain_rate_mmph=16.0, end_s=700.0),
                RainCellSpec(center_m=(6300.0, 9300.0), radius_m=600.0, rain_rate_mmph=25.0, start_s=500.0,
                             end_s=1300.0)]
COMPLEX_ROUGH = [SeaStateStep(from_s=0.0, sea_state=2.0), SeaStateStep(from_s=1800.0, sea_state=3.5)]

SCENARIOS.update({
    "single_island_rain": _weather_variant(
        "single_island", "rain", "single_island with a heavy shower (20 mm/h) drifting across the first lap; "
        "the second lap is clear.", WeatherConfig(rain=SINGLE_RAIN)),
    "single_island_sea": _weather_variant(
        "single_island", "sea", "single_island with the sea rising from state 1.5 on the first lap to state 3 "
        "on the second (NRL sea clutter out to ~800 m, K-distributed wave patches).",
        WeatherConfig(sea_states=SINGLE_ROUGH)),
    "single_island_storm": _weather_variant(
        "single_island", "storm", "single_island: a shower on the first lap in a choppy sea (state 3), a clear "
        "second lap in a calm one (state 1.5).",
        WeatherConfig(rain=SINGLE_RAIN, sea_states=[SeaStateStep(from_s=0.0, sea_state=3.0),
                                                    SeaStateStep(from_s=615.0, sea_state=1.5)])),
    "complex_island_rain": _weather_variant(
        "complex_island", "rain", "complex_island with two showers (16 and 25 mm/h) during the first ~20 minutes "
        "(the east side and the first pass down the middle channel); the rest is clear.",
        WeatherConfig(rain=COMPLEX_RAIN)),
    "complex_island_sea": _weather_variant(
        "complex_island", "sea", "complex_island with the sea rising from state 2 to state 3.5 after 30 minutes "
        "(before the second pass down the middle channel and the second lap).",
        WeatherConfig(sea_states=COMPLEX_ROUGH)),
})

DEFAULT_SCENARIO = "demo"

def _other_day(lap: list[tuple[float, float]], start: int, reverse: bool, offset_m: float
               ) -> list[tuple[float, float]]:
    """A lap of another day over the same waters: started at waypoint ``start``, optionally sailed the
    other way round, and moved ``offset_m`` outwards (away from the lap's centre; negative: inwards)."""
    pts = np.array(lap[start:] + lap[:start], float)
    if reverse:
        pts = pts[::-1]
    centre = pts.mean(axis=0)
    d = pts - centre
    pts = centre + d * (1.0 + offset_m / np.linalg.norm(d, axis=1, keepdims=True))
    return [tuple(map(float, p)) for p in pts]


# Second and third sessions ("other days") of the same waters as single_island / twins_island and of
# small_loop: another session salt (anchored vessels re-drawn, other noise), another sea state, another
# start, direction and offset of the route. For multi-session runs and relocalisation.
SESSIONS: dict[str, SimulationConfig] = {
    "single_island_day2": _island(
        "single_island_day2", "Another day round single_island's island: the loop sailed clockwise from its "
                              "south-east, 120 m further out, rougher sea (a second session).",
        RouteConfig(waypoints_m=_other_day(SINGLE_LAP, 10, True, 120.0), repeat=1, speed_mps=7.5,
                    corner_radius_m=100.0, start_stamp_ns=1_691_020_800_000_000_000),
        salt=11, clutter=ClutterConfig(sea_state=3.0)),
    "single_island_day3": _island(
        "single_island_day3", "A third day round single_island's island: anticlockwise from its north, 80 m "
                              "further in, calm sea (a third session).",
        RouteConfig(waypoints_m=_other_day(SINGLE_LAP, 6, False, -80.0), repeat=1, speed_mps=7.0,
                    corner_radius_m=100.0, start_stamp_ns=1_691_107_200_000_000_000),
        salt=12, clutter=ClutterConfig(sea_state=1.0)),
    "twins_island_day2": _island(
        "twins_island_day2", "Another day by the twin islands: their ellipse sailed the other way, 100 m "
                             "further out, calmer sea (a second session).",
        RouteConfig(waypoints_m=_other_day(TWINS_LAP, 4, True, 100.0), repeat=1, speed_mps=7.0,
                    corner_radius_m=100.0, start_stamp_ns=1_691_020_800_000_000_000),
        salt=13, sensor=SensorConfig(fluctuation=0.9), clutter=ClutterConfig(sea_state=2.5, clutter_texture=1.3)),
    "small_loop_day2": _island(
        "small_loop_day2", "Tiny test sequence: small_loop's waters on another day (512 px, 60 frames), the "
                           "loop sailed clockwise from its far side, 40 m further out, rougher sea.",
        RouteConfig(waypoints_m=_other_day(SMALL_LAP, 8, True, 40.0), repeat=2, speed_mps=8.0,
                    corner_radius_m=30.0, cross_track_sigma_m=10.0, start_stamp_ns=1_691_020_800_000_000_000),
        salt=21, n_frames=60, sensor=SMALL_SENSOR, clutter=ClutterConfig(sea_state=2.5)),
    "small_loop_twins": _island(
        "small_loop_twins", "Tiny test sequence in waters small_loop never sees (512 px, 60 frames): a small "
                            "loop south of the twin islands, 7 km away.",
        RouteConfig(waypoints_m=_ellipse((7300.0, -1400.0), 230.0, 130.0), repeat=2, speed_mps=8.0,
                    corner_radius_m=30.0, cross_track_sigma_m=10.0),
        salt=22, n_frames=60, sensor=SMALL_SENSOR, clutter=ClutterConfig(sea_state=1.5)),
}
SCENARIOS.update(SESSIONS)



def get_scenario(name_or_config: str | SimulationConfig, overrides: dict[str, Any] | None = None) -> SimulationConfig:
    """A preset by name (or a config), with a nested dict of overrides merged over it."""
    if isinstance(name_or_config, SimulationConfig):
        cfg = name_or_config
    else:
        if name_or_config not in SCENARIOS:
            raise ConfigError(f"unknown scenario {name_or_config!r} (known: {', '.join(SCENARIOS)})")
        cfg = SCENARIOS[name_or_config]
    if not overrides:
        return cfg
    from pydantic import ValidationError

    try:
        return SimulationConfig.model_validate(deep_merge(cfg.model_dump(), overrides))
    except ValidationError as err:
        parts = [f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in err.errors()]
        raise ConfigError(f"invalid simulation overrides: {'; '.join(parts)}") from None


def true_frame_poses(cfg: SimulationConfig, seed: int = 0) -> tuple[Trajectory, float]:
    """The true pose at every frame of a scenario (stamps from 0) and its lap length, without rendering.

    Draws the motion from the same random stream as ``Simulator`` (its first spawned child), so the
    poses are those a simulation with this seed writes to ``true_pose.csv``.
    """
    period_s = 60.0 / cfg.sensor.rotation_rpm
    n = cfg.n_frames or default_frame_count(cfg.route, period_s)
    root = np.random.SeedSequence([cfg.session_salt & 0xFFFFFFFF, seed & 0xFFFFFFFF, 7])
    motion = simulate_motion(cfg.route, (n - 1) * period_s + 5.0, np.random.default_rng(root.spawn(1)[0]))
    t = np.arange(n) * period_s
    pose = motion.pose_at(t)
    return Trajectory(np.rint(t * 1e9).astype(np.int64), pose[:, 0], pose[:, 1], pose[:, 2]), motion.lap_length_m


def route_overlap(route: SimulationConfig, other: SimulationConfig, radius_m: float = 50.0, seed: int = 0) -> float:
    """Share of ``route``'s true frame positions within ``radius_m`` of some frame of ``other``.

    How much of a route another session re-visits (e.g. the island routes by ``island_expedition``);
    both in the same world's frame, both with session seed ``seed``.
    """
    from scipy.spatial import cKDTree

    a, _ = true_frame_poses(route, seed)
    b, _ = true_frame_poses(other, seed)
    d_m, _ = cKDTree(b.xy).query(a.xy)
    return float(np.mean(d_m < radius_m))


def scenario_summary(cfg: SimulationConfig, seed: int = 0) -> dict[str, Any]:
    """Frames, route length, laps and revisits of a scenario, from its motion alone (no rendering)."""
    traj, lap_m = true_frame_poses(cfg, seed)
    n, period_s = len(traj), 60.0 / cfg.sensor.rotation_rpm
    st = route_stats(traj, lap_m)
    s = cfg.sensor
    return {"name": cfg.name, "frames": n, "image": f"{s.image_size_px} px @ {s.resolution_m:g} m",
            "route_km": st.length_m / 1000.0, "laps": st.laps, "revisits": st.revisits,
            "revisit_fraction": st.revisit_fraction, "duration_s": (n - 1) * period_s,
            "description": cfg.description}


def scenario_rows(scenarios: dict[str, SimulationConfig] | None = None) -> list[dict[str, Any]]:
    return [scenario_summary(cfg) for cfg in (scenarios or SCENARIOS).values()]
