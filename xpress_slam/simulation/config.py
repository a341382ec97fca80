"""Config of the X-band radar simulator: one pydantic section per part of the simulation.

The defaults are the MOANA Island radar (2048 px, 3.25 m/px, 3328 m, 24 rpm) and plain radar
physics (beam width, pulse length, sea clutter falling off with range); presets in
``scenarios.py`` change only what makes each route what it is.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from ..config_base import Section

Point = tuple[float, float]


class IslandSpec(Section):
    """One island: a noise-perturbed star-shaped polygon with a height profile."""

    center_m: Point
    radius_m: float = Field(gt=0, description="Mean radius of the shoreline.")
    roughness: float = Field(0.25, ge=0, le=0.8, description="Relative amplitude of the shoreline's wiggles.")
    elongation: float = Field(1.0, ge=0.2, le=5.0, description="Ratio of the long to the short axis.")
    orientation_deg: float = 0.0
    peak_height_m: float = Field(60.0, gt=0, description="Height of the island's top above the sea.")


class AnchorageSpec(Section):
    """An anchorage zone: its vessels are re-drawn every session, their number stays alike."""

    center_m: Point
    radius_m: float = Field(gt=0)
    n_vessels: int = Field(ge=0, description="Mean number of anchored vessels; each session draws +-15 %.")
    length_m: tuple[float, float] = Field((60.0, 220.0), description="Range of hull lengths.")


class PierSpec(Section):
    """A pier or breakwater: a thin straight structure (a few metres high)."""

    start_m: Point
    end_m: Point
    width_m: float = Field(12.0, gt=0)
    height_m: float = Field(5.0, gt=0)


class CanalSpec(Section):
    """A narrow winding channel between two banks, with quays, moored boats and posts repeating."""

    start_m: Point = (0.0, -3000.0)
    length_m: float = Field(9000.0, gt=0)
    heading_deg: float = Field(90.0, description="Compass heading of the channel's axis (0 = north).")
    width_m: float = Field(220.0, gt=20)
    meander_amplitude_m: float = Field(250.0, ge=0)
    meander_wavelength_m: float = Field(3500.0, gt=0)
    bank_height_m: float = Field(6.0, gt=0)
    structure_spacing_m: float = Field(160.0, gt=10, description="Spacing of repeated quay structures.")


class WorldConfig(Section):
    """The static world (islands, coast, piers, buoys) and where the anchorages are.

    Everything here is drawn from ``seed`` only, so sessions that share this section share the world.
    """

    seed: int = Field(2023, description="World seed: shoreline shapes, buoys, coast.")
    origin_lat_deg: float = Field(35.06, ge=-90, le=90, description="Geodetic origin of the local ENU frame.")
    origin_lon_deg: float = Field(129.06, ge=-180, le=180)
    islands: list[IslandSpec] = Field(default_factory=list)
    anchorages: list[AnchorageSpec] = Field(default_factory=list)
    piers: list[PierSpec] = Field(default_factory=list)
    coast_y_m: float | None = Field(None, description="A mainland coast north of this ENU northing (None: none).")
    coast_height_m: float = Field(120.0, gt=0)
    canal: CanalSpec | None = None
    n_buoys: int = Field(12, ge=0, description="Navigation buoys scattered over the world (static).")
    buoy_height_m: float = Field(4.0, gt=0)
    n_moving_vessels: int = Field(4, ge=0, description="Vessels under way on their own tracks (per session).")
    extent_m: tuple[float, float, float, float] = Field(
        (-6000.0, -6000.0, 16000.0, 16000.0), description="xmin, ymin, xmax, ymax of the world.")
    raster_cell_m: float = Field(3.0, gt=0.5, description="Cell of the static world raster.")
    max_raster_cells: int = Field(40_000_000, gt=10_000, description="Cells above which the cell grows.")


class RouteConfig(Section):
    """The own ship: a smooth closed route through waypoints, sailed at 3-8 m/s."""

    waypoints_m: list[Point] = Field(default_factory=lambda: [(0.0, -1500.0), (1500.0, 0.0), (0.0, 1500.0),
                                                              (-1500.0, 0.0)])
    repeat: int = Field(2, ge=1, description="How many times the closed waypoint loop is sailed.")
    corner_radius_m: float = Field(250.0, ge=0, description="Rounding of the corners at the waypoints.")
    speed_mps: float = Field(6.0, ge=3.0, le=8.0, description="Mean speed over ground.")
    speed_variation_mps: float = Field(0.8, ge=0, description="Std of the slow speed changes.")
    yaw_jitter_deg: float = Field(3.0, ge=0, description="Std of the smooth heading jitter (waves, helm).")
    yaw_jitter_tau_s: float = Field(6.0, gt=0, description="Correlation time of the jitter.")
    start_stamp_ns: int = Field(1_690_855_200_000_000_000, gt=0, description="Stamp of the first frame.")
    cross_track_sigma_m: float = Field(25.0, ge=0, description="Slow drift off the planned track (laps differ).")
    cross_track_scale_m: float = Field(600.0, gt=0, description="Along-track correlation of that drift.")
    antenna_height_m: float = Field(12.0, gt=0)


class SensorConfig(Section):
    """The X-band radar; defaults from the MOANA Island sequences."""

    image_size_px: int = Field(2048, ge=64)
    resolution_m: float = Field(3.25, gt=0, description="Metres per pixel of the Cartesian image.")
    max_range_m: float = Field(3328.0, gt=0)
    min_range_m: float = Field(75.0, ge=0, description="Blind zone.")
    rotation_rpm: float = Field(24.0, gt=0, description="Antenna turns per minute; one frame per turn.")
    rotation_direction: Literal["clockwise", "counterclockwise"] = Field(
        "clockwise", description="Sense of the antenna's turn seen from above; every turn starts at the bow.")
    stamp_moment: Literal["start", "middle", "end"] = Field(
        "middle", description="Which moment of the turn a frame's stamp (and its true pose) names.")
    intra_scan_motion: bool = Field(
        True, description="Render each spoke from the ship's pose at the moment it is swept, as a real radar "
        "sees it (false: the whole turn from the pose at the stamp, an undistorted image).")
    n_azimuth: int = Field(2048, ge=64, description="Spokes (azimuth cells) per turn of the simulated polar scan.")
    n_range: int | None = Field(None, ge=16, description="Range bins; None: max_range / resolution.")
    beam_width_deg: float = Field(1.5, ge=0, description="Horizontal -3 dB beam width (azimuth smear).")
    pulse_length_m: float = Field(22.0, ge=0, description="c * tau / 2: echoes stretch this far in range.")
    land_reflectivity_db: float = Field(
        16.0, description="Backscatter per polar cell of land facing the radar, dB over the noise at 1 km.")
    fluctuation: float = Field(0.6, ge=0, description="Std (natural log) of the per-scan echo fluctuation.")
    fluctuation_scale_m: float = Field(40.0, gt=0, description="Correlation length of the fluctuation.")
    speckle: bool = Field(True, description="Rayleigh speckle on every cell (off: mean power only).")
    speckle_looks: int = Field(3, ge=1, le=16, description="Independent looks averaged per cell (pulse integration).")
    noise_floor_db: float = Field(0.0, description="Thermal noise power (the dB reference).")
    display_threshold_db: float = Field(9.0, description="Power above the noise floor that shows as 1.")
    display_range_db: float = Field(25.0, gt=0, description="dB from the threshold to full brightness.")
    range_loss_exponent: float = Field(1.0, ge=0, description="Echo power ~ (r / 1 km)^-n after the STC.")

    @model_validator(mode="after")
    def _check_ranges(self) -> "SensorConfig":
        if self.min_range_m >= self.max_range_m:
            raise ValueError("min_range_m must be below max_range_m")
        return self


class ClutterConfig(Section):
    """Sea clutter, rain and multipath: what the radar sees that is not a target."""

    sea_state: float = Field(2.0, ge=0, le=6, description="Douglas sea state; 0 turns sea clutter off.")
    sea_clutter_db_calm: float = Field(8.0, description="Clutter power at 200 m over the noise at sea state 0+.")
    sea_clutter_db_per_state: float = Field(4.0, description="Extra clutter power at 200 m per sea state, dB.")
    sea_clutter_falloff: float = Field(3.0, ge=0, description="Power falls as range^-n beyond 200 m.")
    upwind_deg: float = Field(45.0, description="Compass direction the wind comes from (clutter strongest).")
    clutter_texture: float = Field(1.0, ge=0, description="Std (log) of the slow clutter texture (K-like).")
    rain_cells: int = Field(0, ge=0, description="Rain cells drawn per session near the route.")
    rain_db: float = Field(9.0, description="Peak rain return over the noise floor.")
    rain_radius_m: tuple[float, float] = Field((400.0, 1200.0))
    multipath_db: float | None = Field(None, description="Ghosts at twice the range, this many dB down.")
    sidelobe_db: float | None = Field(None, description="Strong echoes leak into all bearings, dB down.")


class RainCellSpec(Section):
    """One rain shower: a convective cell that drifts with the wind, grows, rains and dies away."""

    center_m: Point = Field(description="ENU position of the cell's centre at t = 0 (it drifts from there).")
    radius_m: float = Field(700.0, gt=0, description="Gaussian radius (std) of the rain rate about the centre.")
    rain_rate_mmph: float = Field(16.0, gt=0, le=200, description="Peak rain rate at the centre, mm/h "
                                  "(4 moderate, 16 heavy, 50 a violent shower core).")
    start_s: float = Field(0.0, description="Seconds after the first frame when the cell starts to rain.")
    end_s: float | None = Field(None, description="Seconds after the first frame when it has rained out "
                                "(None: it lasts the whole sequence).")
    ramp_s: float = Field(120.0, ge=0, description="Growth and decay time: the rate ramps up after start_s "
                        "and down before end_s.")


class SeaStateStep(Section):
    """From ``from_s`` seconds after the first frame on, the sea has this Douglas sea state."""

    from_s: float = 0.0
    sea_state: float = Field(ge=0, le=6)


class WeatherConfig(Section):
    """Rain cells and a changing sea after radar physics (``simulation.weather``).

    Empty (the default) leaves the clutter of ``ClutterConfig`` as it is. Rain reflectivity follows
    the Marshall-Palmer Z-R law and attenuates (two-way, ITU-R P.838 at X band) everything behind
    it; with ``sea_states`` the sea clutter follows the NRL sea-clutter model (grazing angle, sea
    state) with a K-distributed texture on wave crests that move with the waves.
    """

    rain: list[RainCellSpec] = Field(default_factory=list, description="Rain showers of this session.")
    cell_drift_mps: float = Field(6.0, ge=0, description="Speed at which rain cells drift downwind "
                                  "(the steering wind; the wind comes from ClutterConfig.upwind_deg).")
    rain_texture: float = Field(0.5, ge=0, description="Std (natural log) of the rain rate's structure "
                                "inside a cell (a few hundred metres across).")
    rain_dbz_at_threshold: float = Field(28.0, description="Receiver gain: the reflectivity (dBZ) whose echo "
                                         "from 1 km reaches the display threshold (28 dBZ: about 4 mm/h).")
    sea_states: list[SeaStateStep] = Field(default_factory=list, description="The sea state over time "
                                           "(e.g. calm on the first lap, rough on the second); empty: the "
                                           "range power law of ClutterConfig.")
    sea_transition_s: float = Field(60.0, ge=0, description="The sea clutter level ramps over this long "
                                    "from one sea state to the next.")
    wave_patch_scale: float = Field(1.0, gt=0, description="Wavelength of the wave-crest pattern relative to "
                                    "the fully developed sea's dominant wavelength.")
    sea_spike_life_s: float = Field(1.0, ge=0, description="Life (s) of the sea texture's spikes; "
                                    "0: a frozen crest pattern that only moves.")


class GpsConfig(Section):
    """GNSS fixes: metre-level noise (a slow random walk plus white), optional dropouts."""

    rate_hz: float = Field(1.0, gt=0, le=20)
    white_sigma_m: float = Field(0.8, ge=0)
    walk_sigma_m: float = Field(1.5, ge=0, description="Std of the slow, correlated error.")
    walk_tau_s: float = Field(60.0, gt=0)
    dropouts_per_hour: float = Field(0.0, ge=0)
    dropout_duration_s: tuple[float, float] = Field((10.0, 60.0))


class SimulationConfig(Section):
    """A whole scenario: the world, the route, the radar, clutter and GPS."""

    name: str = "custom"
    description: str = ""
    n_frames: int | None = Field(None, gt=0, description="Frames to simulate; None: the whole route once.")
    session_salt: int = Field(0, description="Mixed with the seed so that presets draw different sessions.")
    world: WorldConfig = Field(default_factory=WorldConfig)
    route: RouteConfig = Field(default_factory=RouteConfig)
    sensor: SensorConfig = Field(default_factory=SensorConfig)
    clutter: ClutterConfig = Field(default_factory=ClutterConfig)
    weather: WeatherConfig = Field(default_factory=WeatherConfig)
    gps: GpsConfig = Field(default_factory=GpsConfig)
