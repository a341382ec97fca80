"""Weather for the radar simulator: rain cells and a sea state that changes over time (pure functions).

Everything here is a field over world (ENU) coordinates at a time: the sensor asks for it at the
world position of each of its polar cells (arrays that broadcast to (n_azimuth, n_range)), so it
does not matter from which pose each spoke was seen.

Rain (``RainCellSpec``): a convective cell of Gaussian rain-rate profile with a log-normal inner
structure, drifting downwind, ramping up after it starts and down before it ends.

* Reflectivity: Marshall-Palmer ``Z = 200 R^1.6`` (mm^6 m^-3, R in mm/h), i.e. +16 dB per decade of
  rain rate. Rain is a volume target: its echo power falls as r^-2 (beam-filling), two powers of
  range slower than a point target's r^-4, so after the sensor's point-target range law it gains
  20 log10(r / 1 km) dB. ``WeatherConfig.rain_dbz_at_threshold`` is the receiver gain: the
  reflectivity that shows at the display threshold from 1 km.
* Attenuation: ITU-R P.838-3 specific attenuation ``k R^alpha`` dB/km at 9.4 GHz (horizontal
  polarisation, interpolated between the 8 and 10 GHz coefficients), two-way, integrated along each
  bearing: everything behind the rain (land, sea, the far side of the cell) comes back weaker.

Sea (``WeatherConfig.sea_states``): the NRL sea-clutter model (Gregers-Hansen and Mital 2012,
horizontal polarisation) gives the reflectivity sigma_0 from the grazing angle and the sea state,
times the GIT model's multipath (interference) loss below the critical grazing angle;
the clutter cell's area grows with range (one power of r over the point-target law). The level is
tied to ``ClutterConfig`` at sea state 2 and 200 m, so the sea states compare as the model says.
The texture is K-distributed: a Gamma texture of shape nu (Ward's empirical fit to grazing angle,
cell area, polarisation and aspect to the swell) laid on a field of wave crests of the fully
developed sea's dominant wavelength (Pierson-Moskowitz), which moves downwind with the waves'
phase speed; the sensor's speckle multiplies it (compound K distribution). The texture does not
last: breaking crests and sea spikes live about a second (``WeatherConfig.sea_spike_life_s``), so
the moving field is a blend of two independent views of the crest field that hands over from one to
the next every spike life (the statistics of one frame are unchanged). A frozen pattern that only moved would
make the same spikes reappear a wavelength on in the next antenna turn (at sea state 1.5 the waves
run 11 m per 2.5 s turn, 0.86 of their wavelength), which a real sea does not do.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from .config import ClutterConfig, SensorConfig, WeatherConfig

GRAVITY_MPS2 = 9.81
RADAR_FREQUENCY_GHZ = 9.41
"""X-band marine radar (IMO 9.3-9.5 GHz)."""
EARTH_RADIUS_4_3_M = 4.0 / 3.0 * 6_371_000.0
"""Effective earth radius of the standard atmosphere (refraction)."""
ITU_RAIN_K, ITU_RAIN_ALPHA = 0.0094, 1.29
"""ITU-R P.838-3 specific attenuation k R^alpha (dB/km, R in mm/h), horizontal, about 9.4 GHz."""
NRL_HH = (-73.00, 20.78, 7.351, 25.65, 0.00540)
"""NRL sea-clutter model coefficients c1..c5, horizontal polarisation (marine radars transmit H)."""
WARD_K_POL_HH = 2.09
"""Polarisation term of Ward's empirical K-distribution shape (HH)."""
SEA_STATE_WIND_MPS = np.array([0.0, 3.0, 5.0, 7.5, 9.5, 12.0, 15.0])
"""Wind speed of a fully developed sea at Douglas sea states 0..6 (approximate, WMO tables)."""
REFERENCE_RANGE_M, REFERENCE_SEA_STATE = 200.0, 2.0
"""Where the NRL level is tied to the ``ClutterConfig`` level (range, sea state)."""
WAVE_TILE_CELLS, WAVE_TILE_CELL_M = 512, 6.0
"""The periodic wave-crest field: 512 x 512 cells of 6 m (3 km; it repeats beyond)."""
NU_LEVELS = np.geomspace(0.1, 20.0, 24)
"""K shape parameters the texture table is computed for (Ward's fit is clipped to this range)."""
TEXTURE_LEVELS = 256
RAIN_STRUCTURE_WAVES = 24
"""Plane waves summed into the log-normal structure inside a rain cell."""


def rain_dbz(rain_rate_mmph: np.ndarray) -> np.ndarray:
    """Radar reflectivity factor in dBZ of a rain rate (Marshall-Palmer Z = 200 R^1.6)."""
    r = np.maximum(np.asarray(rain_rate_mmph, np.float64), 1e-6)
    return 10.0 * np.log10(200.0) + 16.0 * np.log10(r)


def rain_attenuation_db_per_km(rain_rate_mmph: np.ndarray) -> np.ndarray:
    """One-way specific attenuation of rain at X band, dB/km (ITU-R P.838-3)."""
    return ITU_RAIN_K * np.maximum(np.asarray(rain_rate_mmph, np.float64), 0.0) ** ITU_RAIN_ALPHA


def grazing_angle_rad(range_m: np.ndarray, antenna_height_m: float) -> np.ndarray:
    """Grazing angle on the sea seen from an antenna ``antenna_height_m`` up (4/3 earth)."""
    r = np.maximum(np.asarray(range_m, np.float64), antenna_height_m)
    return np.maximum(np.arcsin(np.clip(antenna_height_m / r - r / (2.0 * EARTH_RADIUS_4_3_M), 0.0, 1.0)), 1e-4)


def nrl_sigma0_db(grazing_rad: np.ndarray, sea_state: float, frequency_ghz: float = RADAR_FREQUENCY_GHZ
                  ) -> np.ndarray:
    """Sea reflectivity sigma_0 (dB m^2/m^2), NRL model, HH, grazing 0.1-60 deg, sea state 0-6."""
    c1, c2, c3, c4, c5 = NRL_HH
    psi = np.degrees(np.asarray(grazing_rad, np.float64))
    ss = float(sea_state)
    return (c1 + c2 * np.log10(np.sin(np.radians(psi)))
            + (27.5 + c3 * psi) * np.log10(frequency_ghz) / (1.0 + 0.95 * psi)
            + c4 * (1.0 + ss) ** (1.0 / (2.0 + 0.085 * psi + 0.033 * ss)) + c5 * psi ** 2)


def interference_factor(grazing_rad: np.ndarray, sea_state: float,
                        wavelength_m: float = 0.2998 / RADAR_FREQUENCY_GHZ) -> np.ndarray:
    """Low-grazing multipath loss of sea clutter (GIT model): s^4 / (1 + s^4), s the phase roughness.

    Below the critical grazing angle the direct and sea-reflected rays cancel and sigma_0 falls as
    psi^4 instead of psi^2; s = (14.4 lambda + 5.5) psi h_av / lambda, h_av = 0.00452 U^2.5 the mean
    wave height at wind speed U = 3.16 SS^0.8 m/s.
    """
    u = 3.16 * max(float(sea_state), 0.1) ** 0.8
    h_av = 0.00452 * u ** 2.5
    s = (14.4 * wavelength_m + 5.5) * np.asarray(grazing_rad, np.float64) * h_av / wavelength_m
    return s ** 4 / (1.0 + s ** 4)


def ward_k_shape(grazing_rad: np.ndarray, cell_area_m2: np.ndarray, swell_aspect_rad: np.ndarray | float = 0.0
                 ) -> np.ndarray:
    """K-distribution shape nu (Ward's empirical fit, HH), clipped to ``NU_LEVELS``: small = spiky."""
    psi_deg = np.degrees(np.asarray(grazing_rad, np.float64))
    log_nu = (2.0 / 3.0) * np.log10(psi_deg) + 0.625 * np.log10(np.maximum(cell_area_m2, 1.0)) - WARD_K_POL_HH \
        - np.cos(2.0 * np.asarray(swell_aspect_rad)) / 3.0
    return np.clip(10.0 ** log_nu, NU_LEVELS[0], NU_LEVELS[-1])


def dominant_wave(sea_state: float) -> tuple[float, float]:
    """(wavelength m, phase speed m/s) of a fully developed sea (Pierson-Moskowitz peak)."""
    u = float(np.interp(sea_state, np.arange(len(SEA_STATE_WIND_MPS)), SEA_STATE_WIND_MPS))
    u = max(u, 1.0)
    omega = 0.877 * GRAVITY_MPS2 / u
    return 2.0 * np.pi * GRAVITY_MPS2 / omega ** 2, GRAVITY_MPS2 / omega


@lru_cache(maxsize=1)
def _gamma_table() -> np.ndarray:
    """(len(NU_LEVELS), TEXTURE_LEVELS) float32: mean-1 Gamma(nu) quantiles at the texture levels."""
    from scipy.stats import gamma

    u = (np.arange(TEXTURE_LEVELS) + 0.5) / TEXTURE_LEVELS
    table = np.stack([gamma.ppf(u, nu) / nu for nu in NU_LEVELS])
    table /= table.mean(axis=1, keepdims=True)  # exactly mean 1 over the quantised levels
    return table.astype(np.float32)


def _wave_tile(seed: int, wavelength_m: float, toward_rad: float) -> np.ndarray:
    """float32 unit-variance periodic Gaussian field of crests ``wavelength_m`` apart.

    The spectrum is a ring at the dominant wavenumber (relative width 0.25) spread +-25 deg about the
    direction the waves run to, so crests are long across the wind and short along it.
    """
    n, d = WAVE_TILE_CELLS, WAVE_TILE_CELL_M
    rng = np.random.default_rng(seed)
    k = 2.0 * np.pi * np.fft.fftfreq(n, d)
    kx, ky = np.meshgrid(k, k)  # columns: east, rows: north
    kp = 2.0 * np.pi / wavelength_m
    kk = np.hypot(kx, ky)
    ang = np.angle(np.exp(1j * (np.arctan2(ky, kx) - toward_rad)))
    spectrum = np.exp(-0.5 * ((kk - kp) / (0.25 * kp)) ** 2) * np.exp(-0.5 * (ang / np.radians(25.0)) ** 2)
    field = np.fft.ifft2(np.sqrt(spectrum) * (rng.standard_normal((n, n)) + 1j * rng.standard_normal((n, n)))).real
    field /= max(field.std(), 1e-12)
    return field.astype(np.float32)


@dataclass
class WeatherState:
    """The weather at one time: rain cells where they are then and the sea as it is then."""

    t_s: float
    rain_center_m: np.ndarray
    """(k, 2) ENU centres of the cells at t_s."""
    rain_radius_m: np.ndarray
    rain_rate_mmph: np.ndarray
    """(k,) peak rate at t_s (0: not raining)."""
    rain_phase: np.ndarray
    """(k, n_waves, 3) wavenumbers (east, north, rad/m) and phases of each cell's inner structure."""
    rain_texture: float
    sea_state: float | None
    """Douglas sea state at t_s; None: the sea of ``ClutterConfig`` (no weather)."""
    wave_tile: np.ndarray | None
    """Unit-variance Gaussian crest field (``_wave_tile``) of the current sea state."""
    wave_offset_m: tuple[tuple[float, float], ...]
    """ENU offsets of the views of the crest field blended at t_s (the waves' run plus each view's shift)."""
    wave_weight: tuple[float, ...]
    """Weights of those views (squares sum to 1: the blend stays a unit-variance Gaussian field)."""
    toward_rad: float
    """ENU direction the wind (and the waves, and the rain) go to."""

    @property
    def raining(self) -> bool:
        return bool(np.any(self.rain_rate_mmph > 0))

    def rain_rate(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """Rain rate (mm/h, float32) at world positions (broadcasting arrays)."""
        x = np.asarray(x_m, np.float32)
        y = np.asarray(y_m, np.float32)
        out = np.zeros(np.broadcast_shapes(x.shape, y.shape), np.float32)
        for k in np.flatnonzero(self.rain_rate_mmph > 0):
            dx, dy = x - np.float32(self.rain_center_m[k, 0]), y - np.float32(self.rain_center_m[k, 1])
            rad = float(self.rain_radius_m[k])
            d2 = dx * dx + dy * dy
            near = d2 < np.float32((3.5 * rad) ** 2)
            if not near.any():
                continue
            g = np.zeros(out.shape, np.float32)
            for kx, ky, ph in self.rain_phase[k]:
                g += np.cos(np.float32(kx) * dx + np.float32(ky) * dy + np.float32(ph))
            g *= np.float32(self.rain_texture * np.sqrt(2.0 / len(self.rain_phase[k])))
            rate = np.exp(g - np.float32(0.5 * self.rain_texture ** 2) - d2 / np.float32(2.0 * rad * rad))
            out += np.where(near, np.float32(self.rain_rate_mmph[k]) * rate, np.float32(0.0))
        return out

    def sea_texture(self, x_m: np.ndarray, y_m: np.ndarray, nu: np.ndarray) -> np.ndarray:
        """Mean-1 K texture (float32) at world positions: Gamma(nu) quantiles of the wave-crest field."""
        if self.wave_tile is None:
            return np.ones(np.broadcast_shapes(np.shape(x_m), np.shape(y_m)), np.float32)
        from scipy.special import ndtr

        n, d = WAVE_TILE_CELLS, WAVE_TILE_CELL_M
        x = np.asarray(x_m, np.float32)
        y = np.asarray(y_m, np.float32)
        g = None
        for (ox, oy), w in zip(self.wave_offset_m, self.wave_weight):
            if w == 0.0:
                continue
            col = np.mod((x - np.float32(ox)) / np.float32(d), n).astype(np.float32)
            row = np.mod((y - np.float32(oy)) / np.float32(d), n).astype(np.float32)
            view = cv2.remap(self.wave_tile, col, row, cv2.INTER_NEAREST, borderMode=cv2.BORDER_WRAP)
            g = view * np.float32(w) if g is None else g + view * np.float32(w)
        u = np.clip(ndtr(g) * TEXTURE_LEVELS, 0, TEXTURE_LEVELS - 1).astype(np.uint8)
        nu_idx = np.clip(np.searchsorted(NU_LEVELS, nu), 0, len(NU_LEVELS) - 1)
        return _gamma_table()[nu_idx, u]


class Weather:
    """A session's weather over time (``WeatherConfig``); ``at(t_s)`` gives the state of one frame."""

    def __init__(self, cfg: WeatherConfig, clutter: ClutterConfig, seed: int | np.random.SeedSequence = 0):
        self.cfg, self.clutter = cfg, clutter
        rng = np.random.default_rng(seed)
        frm = np.radians(clutter.upwind_deg)  # compass direction the wind comes from
        self.toward_rad = float(np.arctan2(-np.cos(frm), -np.sin(frm)))  # ENU angle it blows to
        n_waves = RAIN_STRUCTURE_WAVES
        self._phase = []
        for spec in cfg.rain:  # inner structure: a few hundred metres to a kilometre across
            lam = rng.uniform(0.3, 1.0, n_waves) * spec.radius_m
            ang = rng.uniform(0.0, 2.0 * np.pi, n_waves)
            self._phase.append(np.stack([2 * np.pi / lam * np.cos(ang), 2 * np.pi / lam * np.sin(ang),
                                         rng.uniform(0.0, 2.0 * np.pi, n_waves)], axis=1))
        steps = sorted(cfg.sea_states, key=lambda s: s.from_s)
        self._steps = steps
        tile_seed = int(rng.integers(2 ** 31))
        self._view_seed = tile_seed
        self._tiles = {}
        for s in steps:
            if s.sea_state not in self._tiles:
                wavelength, _ = dominant_wave(s.sea_state)
                self._tiles[s.sea_state] = _wave_tile(tile_seed, wavelength * cfg.wave_patch_scale, self.toward_rad)

    @property
    def sea_steps(self) -> list:
        """The sea-state steps in time order."""
        return list(self._steps)

    @property
    def has_sea(self) -> bool:
        return bool(self._steps)

    @property
    def active(self) -> bool:
        return bool(self._steps or self.cfg.rain)

    def sea_state_at(self, t_s: float) -> float | None:
        """The sea state at t_s: the latest step begun, ramping linearly over ``sea_transition_s``."""
        if not self._steps:
            return None
        level = self._steps[0].sea_state
        for prev, step in zip(self._steps[:-1], self._steps[1:]):
            if t_s >= step.from_s:
                ramp = self.cfg.sea_transition_s
                w = 1.0 if ramp <= 0 else min((t_s - step.from_s) / ramp, 1.0)
                level = prev.sea_state + w * (step.sea_state - prev.sea_state)
        return float(level)

    def rain_envelope(self, t_s: float) -> np.ndarray:
        """(k,) fraction of each cell's peak rate at t_s: 0 before start / after end, ramps between."""
        out = np.zeros(len(self.cfg.rain))
        for k, spec in enumerate(self.cfg.rain):
            end = np.inf if spec.end_s is None else spec.end_s
            if not spec.start_s <= t_s <= end:
                continue
            ramp = max(spec.ramp_s, 1e-6)
            out[k] = min(1.0, (t_s - spec.start_s) / ramp if spec.start_s > 0 else 1.0, (end - t_s) / ramp)
        return out

    def at(self, t_s: float) -> WeatherState:
        cfg = self.cfg
        drift = cfg.cell_drift_mps * t_s * np.array([np.cos(self.toward_rad), np.sin(self.toward_rad)])
        centers = np.array([s.center_m for s in cfg.rain], float).reshape(-1, 2) + drift
        radius = np.array([s.radius_m for s in cfg.rain], float)
        rate = np.array([s.rain_rate_mmph for s in cfg.rain], float) * self.rain_envelope(t_s)
        ss = self.sea_state_at(t_s)
        tile, offsets, weights = None, ((0.0, 0.0),), (1.0,)
        if ss is not None:
            current = max((s for s in self._steps if s.from_s <= t_s), key=lambda s: s.from_s, default=self._steps[0])
            tile = self._tiles[current.sea_state]
            _, speed = dominant_wave(current.sea_state)
            run = (speed * t_s * np.cos(self.toward_rad), speed * t_s * np.sin(self.toward_rad))
            offsets, weights = self._views(t_s, run)
        phase = np.array(self._phase).reshape(len(cfg.rain), RAIN_STRUCTURE_WAVES, 3)
        return WeatherState(t_s, centers, radius, rate, phase,
                            cfg.rain_texture, ss, tile, offsets, weights, self.toward_rad)

    def _views(self, t_s: float, run_m: tuple[float, float]
               ) -> tuple[tuple[tuple[float, float], ...], tuple[float, ...]]:
        """The views of the crest field blended at t_s: view k is shifted by a random offset of its
        own (an independent patch of the stationary field) and lives over [k - 1, k + 1) spike lives,
        fading in and out as cos / sin of the phase within the life (unit variance throughout)."""
        life = self.cfg.sea_spike_life_s
        if life <= 0:
            return ((run_m[0], run_m[1]),), (1.0,)
        span = WAVE_TILE_CELLS * WAVE_TILE_CELL_M
        k = int(np.floor(t_s / life))
        f = t_s / life - k
        out = []
        for epoch in (k, k + 1):
            sx, sy = np.random.default_rng([self._view_seed, epoch & 0x7FFFFFFF]).uniform(0.0, span, 2)
            out.append((run_m[0] + sx, run_m[1] + sy))
        return tuple(out), (float(np.cos(0.5 * np.pi * f)), float(np.sin(0.5 * np.pi * f)))


def rain_power(rate_mmph: np.ndarray, range_m: np.ndarray, range_gain_db: np.ndarray, sensor: SensorConfig,
               cfg: WeatherConfig) -> np.ndarray:
    """Mean rain echo power over the noise (linear, float32) of cells with these rain rates.

    ``range_gain_db`` is the sensor's point-target range law at ``range_m``; a volume target gains
    20 log10(r / 1 km) on it.
    """
    r_km = np.maximum(np.asarray(range_m, np.float64), 1.0) / 1000.0
    db = sensor.display_threshold_db + rain_dbz(rate_mmph) - cfg.rain_dbz_at_threshold + 20.0 * np.log10(r_km) \
        + range_gain_db
    return np.where(np.asarray(rate_mmph) > 0.01, 10.0 ** (db / 10.0), 0.0).astype(np.float32)


def two_way_transmission(rate_mmph: np.ndarray, step_m: float) -> np.ndarray:
    """Share of the power that comes back through the rain in front of each cell (range = last axis)."""
    att_db = 2.0 * np.cumsum(rain_attenuation_db_per_km(rate_mmph), axis=-1) * (step_m / 1000.0)
    return (10.0 ** (-att_db / 10.0)).astype(np.float32)


def sea_clutter_power(range_m: np.ndarray, sea_state: float, antenna_height_m: float, range_gain_db: np.ndarray,
                      clutter: ClutterConfig) -> np.ndarray:
    """Mean sea clutter power over the noise (linear, float32) by range: NRL sigma_0 x cell area.

    Tied to ``ClutterConfig`` at ``REFERENCE_SEA_STATE`` and ``REFERENCE_RANGE_M``: there it gives
    ``sea_clutter_db_calm + REFERENCE_SEA_STATE x sea_clutter_db_per_state``; the cell area adds
    10 log10 r to the point-target range law.
    """
    r = np.maximum(np.asarray(range_m, np.float64), 1.0)
    ref_db = clutter.sea_clutter_db_calm + REFERENCE_SEA_STATE * clutter.sea_clutter_db_per_state
    psi = grazing_angle_rad(r, antenna_height_m)
    psi_ref = grazing_angle_rad(np.array([REFERENCE_RANGE_M]), antenna_height_m)
    sigma = nrl_sigma0_db(psi, sea_state) + 10.0 * np.log10(interference_factor(psi, sea_state))
    sigma_ref = nrl_sigma0_db(psi_ref, REFERENCE_SEA_STATE) + 10.0 * np.log10(
        interference_factor(psi_ref, REFERENCE_SEA_STATE))
    gain_ref = float(np.interp(REFERENCE_RANGE_M, r, range_gain_db))
    db = ref_db + sigma - sigma_ref + 10.0 * np.log10(r / REFERENCE_RANGE_M) + range_gain_db - gain_ref
    return (10.0 ** (db / 10.0)).astype(np.float32)


def truth_masks(sim, index: int, dominance_db: float = 3.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(image, compact-echo mask, clutter mask) of frame ``index`` of a ``SimulatedSequence``.

    The frame is rendered with its mean-power components (``RadarSensor.render_polar``), which are
    resampled to the Cartesian image; ``evaluation.clutter.clutter_truth`` splits the pixels.
    """
    from ..evaluation.clutter import clutter_truth
    from ..radar.polar import polar_to_cartesian

    components: dict[str, np.ndarray] = {}
    image = sim.render(index, components)
    s = sim.sensor.cfg

    def cart(power: np.ndarray) -> np.ndarray:
        return polar_to_cartesian(power, s.resolution_m, s.image_size_px, s.max_range_m)

    echo = components["echo"]
    clutter = components.get("sea", np.zeros_like(echo)) + components.get("rain", np.zeros_like(echo))
    echo_mask, clutter_mask = clutter_truth(cart(echo), cart(clutter), dominance_db)
    return image, echo_mask, clutter_mask
