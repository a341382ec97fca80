"""Simulator weather against known answers: Z-R, attenuation, sea clutter, drift, life time, rendering."""

from __future__ import annotations

import numpy as np
import pytest

from xpress_slam.simulation import ClutterConfig, RadarSensor, SensorConfig, Targets
from xpress_slam.simulation.config import RainCellSpec, SeaStateStep, WeatherConfig
from xpress_slam.simulation.scenarios import SCENARIOS
from xpress_slam.simulation.sensor import footprints
from xpress_slam.simulation.weather import (Weather, grazing_angle_rad, nrl_sigma0_db, rain_attenuation_db_per_km,
                                            rain_dbz, sea_clutter_power, two_way_transmission, ward_k_shape)

SENSOR = SensorConfig(image_size_px=512, resolution_m=6.5, max_range_m=1664.0, min_range_m=75.0, n_azimuth=512,
                      fluctuation=0.0, speckle=False, pulse_length_m=0.0)


def test_marshall_palmer_reflectivity_and_itu_attenuation():
    # Z = 200 R^1.6: 1 mm/h -> 23.0 dBZ, 10 mm/h -> 39.0 dBZ (+16 dB per decade)
    assert rain_dbz(np.array([1.0, 10.0])) == pytest.approx([23.01, 39.01], abs=0.01)
    k = rain_attenuation_db_per_km(np.array([10.0]))[0]
    assert 0.15 < k < 0.25  # ITU-R P.838 at 9.4 GHz, horizontal: about 0.18 dB/km at 10 mm/h
    # two-way through 1 km of 10 mm/h: 2 k dB
    rate = np.full((1, 100), 10.0)
    assert 10.0 * np.log10(two_way_transmission(rate, 10.0)[0, -1]) == pytest.approx(-2.0 * k, rel=1e-3)


def test_nrl_sea_clutter_rises_with_sea_state_and_grazing_angle():
    psi = grazing_angle_rad(np.array([200.0, 1000.0, 3000.0]), 12.0)
    assert np.all(np.diff(psi) < 0)
    calm, rough = nrl_sigma0_db(psi, 1.0), nrl_sigma0_db(psi, 5.0)
    assert np.all(rough > calm + 8.0)
    assert np.all(np.diff(calm) < 0)  # lower grazing angle (farther) -> less reflectivity
    # the NRL model at X band, HH, sea state 2, 3.43 deg grazing: about -45.5 dB
    assert nrl_sigma0_db(np.radians(3.43), 2.0) == pytest.approx(-45.5, abs=0.5)
    # tied to ClutterConfig at sea state 2 and 200 m
    clutter = ClutterConfig()
    r = np.array([200.0, 1000.0])
    gain = -10.0 * np.log10(r / 1000.0)
    db = 10.0 * np.log10(sea_clutter_power(r, 2.0, 12.0, gain, clutter))
    assert db[0] == pytest.approx(clutter.sea_clutter_db_calm + 2.0 * clutter.sea_clutter_db_per_state, abs=1e-3)
    assert db[1] < db[0] - 6.0
    # Ward's K shape: smaller (spikier) at lower grazing angle and for smaller cells
    assert ward_k_shape(np.radians(0.3), 300.0) < ward_k_shape(np.radians(3.0), 300.0)
    assert ward_k_shape(np.radians(1.0), 50.0) < ward_k_shape(np.radians(1.0), 500.0)


def test_rain_cell_drifts_downwind_and_lives_between_start_and_end():
    cfg = WeatherConfig(rain=[RainCellSpec(center_m=(0.0, 0.0), radius_m=500.0, rain_rate_mmph=20.0, start_s=100.0,
                                           end_s=700.0, ramp_s=100.0)], cell_drift_mps=5.0)
    weather = Weather(cfg, ClutterConfig(upwind_deg=90.0), seed=1)  # wind from the east: drifts west
    assert weather.at(50.0).rain_rate_mmph[0] == 0.0
    assert weather.at(150.0).rain_rate_mmph[0] == pytest.approx(10.0)  # half-way up the ramp
    assert weather.at(400.0).rain_rate_mmph[0] == pytest.approx(20.0)
    assert weather.at(650.0).rain_rate_mmph[0] == pytest.approx(10.0)
    assert weather.at(750.0).rain_rate_mmph[0] == 0.0
    assert weather.at(400.0).rain_center_m[0] == pytest.approx([-2000.0, 0.0], abs=1e-6)
    state = weather.at(400.0)
    near, far = state.rain_rate(np.array([-2000.0, -2000.0]), np.array([0.0, 3000.0]))
    assert near > 5.0 and far < 0.05 * near


def test_sea_state_changes_between_laps_with_a_ramp():
    cfg = WeatherConfig(sea_states=[SeaStateStep(from_s=0.0, sea_state=1.0), SeaStateStep(from_s=600.0, sea_state=4.0)],
                        sea_transition_s=100.0)
    weather = Weather(cfg, ClutterConfig(), seed=0)
    assert weather.sea_state_at(10.0) == 1.0
    assert weather.sea_state_at(650.0) == pytest.approx(2.5)
    assert weather.sea_state_at(900.0) == 4.0
    state = weather.at(900.0)
    tex = state.sea_texture(np.linspace(0, 3000, 4000), np.zeros(4000), np.full(4000, 0.5))
    assert tex.mean() == pytest.approx(1.0, rel=0.25) and tex.max() > 4.0  # K texture: mean 1, spiky


def _render(weather_cfg: WeatherConfig, t_s: float = 0.0):
    sensor = RadarSensor(SENSOR, ClutterConfig(sea_state=0.0), seed=1, weather=weather_cfg)
    # a row of strong point targets due north of the ship (the ship heads north: bearing 0)
    ys = np.array([600.0, 1200.0])
    targets = Targets(np.zeros(2), ys, np.full(2, 20.0), np.full(2, 20.0), np.zeros(2), np.full(2, 10.0),
                      np.full(2, 30.0), ["buoy"] * 2)
    comp: dict[str, np.ndarray] = {}
    state = Weather(weather_cfg, ClutterConfig(sea_state=0.0), seed=2).at(t_s)
    sensor.render_polar(np.array([0.0, 0.0, np.pi / 2]), None, targets, footprints(targets, 3.0),
                        np.random.default_rng(0), weather=state, components=comp)
    return sensor, comp


def test_rain_returns_where_it_rains_and_attenuates_what_lies_behind():
    rain = WeatherConfig(rain=[RainCellSpec(center_m=(0.0, 900.0), radius_m=150.0, rain_rate_mmph=50.0)],
                         rain_texture=0.0)
    sensor, wet = _render(rain)
    _, dry = _render(WeatherConfig())
    assert "rain" not in dry
    j900 = int(900.0 / sensor.dr_m)
    assert wet["rain"][0, j900] > 10.0 * wet["rain"][0, int(300.0 / sensor.dr_m)]
    assert wet["rain"][sensor.n_az // 2, j900] == 0.0  # astern: no rain
    # the target in front of the rain is (nearly: the cell's tail) untouched, the one behind it comes back
    # weaker (two-way)
    j600, j1200 = int(600.0 / sensor.dr_m), int(1200.0 / sensor.dr_m)
    assert wet["echo"][0, j600 - 3:j600 + 3].max() == pytest.approx(dry["echo"][0, j600 - 3:j600 + 3].max(), rel=1e-2)
    loss_db = 10.0 * np.log10(dry["echo"][0, j1200 - 3:j1200 + 3].max() / wet["echo"][0, j1200 - 3:j1200 + 3].max())
    path_km = np.sqrt(2 * np.pi) * 0.150  # the Gaussian cell's integral of rate / peak rate along the ray
    expected = 2.0 * rain_attenuation_db_per_km(np.array([50.0]))[0] * path_km  # upper bound (rate^1.29 < peak)
    assert 0.3 * expected < loss_db <= expected * 1.05


def test_weather_is_sampled_from_each_spokes_own_origin():
    """Intra-scan motion: the rain and the sea texture are evaluated at each cell's world point seen from
    its spoke's origin, so one pose per spoke equal to the turn's pose changes nothing, and spokes swept
    from further north see the rain cell nearer."""
    cfg = WeatherConfig(rain=[RainCellSpec(center_m=(0.0, 900.0), radius_m=150.0, rain_rate_mmph=50.0)],
                        rain_texture=0.0, sea_states=[SeaStateStep(from_s=0.0, sea_state=3.0)])
    sensor = RadarSensor(SENSOR, ClutterConfig(sea_state=0.0), seed=1, weather=cfg)
    state = Weather(cfg, ClutterConfig(sea_state=0.0), seed=2).at(0.0)
    none = Targets.empty()
    pose = np.array([0.0, 0.0, np.pi / 2])

    def polar(p):
        comp: dict[str, np.ndarray] = {}
        image = sensor.render_polar(p, None, none, footprints(none, 3.0), np.random.default_rng(0),
                                    weather=state, components=comp)
        return image, comp

    one, one_c = polar(pose)
    tiled, tiled_c = polar(np.tile(pose, (sensor.n_az, 1)))
    assert np.array_equal(one, tiled)
    assert set(one_c) == set(tiled_c) == {"echo", "sea", "rain"}
    for k in one_c:
        assert np.array_equal(one_c[k], tiled_c[k])
    moved = np.tile(pose, (sensor.n_az, 1))
    moved[:, 1] = 300.0  # every spoke swept 300 m further north
    _, moved_c = polar(moved)
    peak_m = sensor.range_m[int(np.argmax(one_c["rain"][0]))]
    moved_peak_m = sensor.range_m[int(np.argmax(moved_c["rain"][0]))]
    assert moved_peak_m == pytest.approx(peak_m - 300.0, abs=4 * sensor.dr_m)


def test_weather_presets_keep_their_clear_session():
    rain, clear = SCENARIOS["single_island_rain"], SCENARIOS["single_island"]
    assert rain.route == clear.route and rain.session_salt == clear.session_salt and rain.world == clear.world
    assert rain.weather.rain and not clear.weather.rain and not clear.weather.sea_states
    sea = SCENARIOS["single_island_sea"].weather.sea_states
    assert sea[0].sea_state < sea[-1].sea_state


def test_sea_texture_moves_with_the_waves_and_decorrelates_from_turn_to_turn():
    """Sea spikes live about a second: the texture at one place is nearly the same 0.05 s later,
    independent one antenna turn (2.5 s) later; a frozen pattern (life 0) is only shifted by the waves."""
    steps = [SeaStateStep(from_s=0.0, sea_state=3.0)]
    x, y = np.meshgrid(np.arange(0.0, 1500.0, 3.0), np.arange(0.0, 1500.0, 3.0))
    nu = np.full(x.shape, 1.0)

    def corr(cfg: WeatherConfig, dt: float) -> float:
        weather = Weather(cfg, ClutterConfig(), seed=0)
        a, b = weather.at(100.0).sea_texture(x, y, nu), weather.at(100.0 + dt).sea_texture(x, y, nu)
        return float(np.corrcoef(a.ravel(), b.ravel())[0, 1])

    living = WeatherConfig(sea_states=steps)
    assert corr(living, 0.05) > 0.8
    assert abs(corr(living, 2.5)) < 0.05
    frozen = WeatherConfig(sea_states=steps, sea_spike_life_s=0.0)
    weather = Weather(frozen, ClutterConfig(), seed=0)
    a = weather.at(100.0)
    b = weather.at(110.0)
    (ax, ay), = a.wave_offset_m
    (bx, by), = b.wave_offset_m
    # the frozen pattern 10 s later is the same pattern, moved by the waves' run
    # (nearest-cell sampling: a few cells on the boundaries of the 6 m grid may differ)
    same = np.isclose(a.sea_texture(x, y, nu), b.sea_texture(x + (bx - ax), y + (by - ay), nu))
    assert same.mean() > 0.95
