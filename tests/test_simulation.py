"""The simulator as a whole: determinism, sessions, presets, GPS, the MOANA round trip and the CLI."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from xpress_slam.cli.app import main
from xpress_slam.datasets import open_sequence
from xpress_slam.errors import ConfigError, XpressSlamError
from xpress_slam.geodesy import LocalFrame
from xpress_slam.geometry import wrap_angle
from xpress_slam.simulation import DEFAULT_SCENARIO, SCENARIOS, SimulationConfig, get_scenario, simulate, \
    simulate_to_folder
from xpress_slam.simulation.route import route_stats
from xpress_slam.types import Sequence

from conftest import STILL

SMALL = get_scenario("small_loop", STILL)
"""The shared fixture's scenario (``conftest``): each turn from one pose."""
TINY = {"sensor": {"image_size_px": 256, "resolution_m": 13.0, "n_azimuth": 512}}


def tiny(name: str = "small_loop", **extra) -> SimulationConfig:
    return get_scenario(name, {**TINY, **extra})


def test_presets_exist_and_validate():
    for name in ("single_island", "twins_island", "complex_island", "island_expedition", "canal", "demo"):
        assert isinstance(SCENARIOS[name], SimulationConfig)
        assert SCENARIOS[name].name == name
    assert DEFAULT_SCENARIO in SCENARIOS
    # the four island presets are parts of one world: same world section, different sessions
    islands = [SCENARIOS[n] for n in ("single_island", "twins_island", "complex_island", "island_expedition")]
    assert all(c.world == islands[0].world for c in islands)
    assert len({c.session_salt for c in islands}) == 4
    assert SCENARIOS["canal"].clutter.multipath_db is not None


def test_simulated_sequence_satisfies_the_protocol():
    sim = simulate(tiny(), seed=0, n_frames=6)
    assert isinstance(sim, Sequence)
    assert len(sim) == 6
    frame = sim[2]
    assert frame.image.shape == (256, 256) and frame.image.dtype == np.uint8
    assert frame.stamp_ns == sim.stamps_ns[2] and frame.index == 2
    assert frame.settings.resolution_m == 13.0 and frame.settings.max_range_m == 1664.0
    assert np.all(np.diff(sim.stamps_ns) == 2_500_000_000)  # 24 rpm
    assert sim.ground_truth.frame == "enu" and len(sim.ground_truth) == 6
    assert sim.geodetic_origin == (SMALL.world.origin_lat_deg, SMALL.world.origin_lon_deg)
    with pytest.raises(IndexError):
        sim[6]


def test_same_seed_gives_identical_frames_in_any_order():
    a = simulate(tiny(), seed=5, n_frames=8)
    b = simulate(tiny(), seed=5, n_frames=8)
    assert np.array_equal(a.render(7), b.render(7))  # b renders frame 7 first
    assert all(np.array_equal(a.render(i), b.render(i)) for i in range(8))
    assert np.array_equal(a.gps.lat_deg, b.gps.lat_deg)
    assert np.array_equal(a.ground_truth.params, b.ground_truth.params)
    c = simulate(tiny(), seed=6, n_frames=8)
    assert not np.array_equal(a.render(3), c.render(3))


def test_same_seed_gives_identical_bytes_on_disk(tmp_path):
    digests = []
    for k in range(2):
        out = simulate_to_folder("small_loop", tmp_path / f"run{k}", seed=11, n_frames=3, overrides=TINY)
        files = sorted(p for p in out.rglob("*") if p.is_file())
        digests.append({p.relative_to(out).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest() for p in files})
    assert digests[0] == digests[1]
    assert len([k for k in digests[0] if k.endswith(".png")]) == 3


def test_new_session_moves_anchored_vessels_not_islands():
    a = simulate(tiny(), seed=0, n_frames=2)
    b = simulate(tiny(), seed=1, n_frames=2)
    # the islands and their raster are the same world
    assert len(a.static_world.land) == len(b.static_world.land)
    assert all(np.array_equal(p.outline_m, q.outline_m) for p, q in zip(a.static_world.land, b.static_world.land))
    assert np.array_equal(a.raster.height_dm, b.raster.height_dm)
    assert np.array_equal(a.static_world.static_targets.xy, b.static_world.static_targets.xy)  # buoys
    # anchored vessels: re-drawn, similar density in every zone
    pa, pb = a.session.anchored.xy, b.session.anchored.xy
    assert len(pa) > 10 and len(pb) > 10
    nearest = np.min(np.linalg.norm(pa[:, None] - pb[None], axis=-1), axis=1)
    assert np.median(nearest) > 30.0
    for zone in a.config.world.anchorages:
        na = np.sum(np.linalg.norm(pa - zone.center_m, axis=1) <= zone.radius_m + 1)
        nb = np.sum(np.linalg.norm(pb - zone.center_m, axis=1) <= zone.radius_m + 1)
        assert abs(na - nb) <= max(2, 0.35 * zone.n_vessels)
        assert na >= 0.8 * zone.n_vessels - 1


@pytest.mark.parametrize("seed", [0, 1])
def test_expedition_re_sails_each_island_route(seed):
    """Inter-session place recognition needs the expedition to re-visit each island route's places:
    within 50 m (a revisit, well inside the 100 m evaluation radius) of >= 20 % of its true frame poses."""
    from xpress_slam.simulation.scenarios import route_overlap, true_frame_poses

    exp = SCENARIOS["island_expedition"]
    assert 1000 <= len(true_frame_poses(exp, seed)[0]) <= 2000
    for name in ("single_island", "twins_island", "complex_island"):
        share = route_overlap(SCENARIOS[name], exp, 50.0, seed)
        assert share >= 0.2, (name, share)
    assert route_overlap(SCENARIOS["single_island"], SCENARIOS["twins_island"], 50.0, seed) == 0.0  # far apart


def test_true_frame_poses_are_the_simulated_ones():
    from xpress_slam.simulation.scenarios import true_frame_poses

    cfg = tiny(n_frames=6)
    traj, _ = true_frame_poses(cfg, seed=3)
    gt = simulate(cfg, seed=3).ground_truth
    assert len(traj) == len(gt) == 6
    np.testing.assert_allclose(traj.xy, gt.xy, atol=1e-9)
    np.testing.assert_allclose(traj.yaw, gt.yaw, atol=1e-9)


def test_route_speed_heading_and_revisits():
    sim = simulate(tiny(), seed=2)
    gt = sim.ground_truth
    dt = np.diff(gt.stamps_ns) * 1e-9
    speed = np.hypot(np.diff(gt.x), np.diff(gt.y)) / dt
    assert speed.min() > 2.9 and speed.max() < 8.1
    course = np.arctan2(np.diff(gt.y), np.diff(gt.x))
    off = wrap_angle(gt.yaw[1:] - course)
    assert np.degrees(np.std(off)) < 6.0  # heading follows the route, plus a few degrees of jitter
    assert np.degrees(np.abs(np.diff(off)).max()) < 6.0  # smooth between antenna turns
    st = route_stats(gt)
    assert st.revisits >= 1 and st.revisit_fraction > 0.1
    assert sim.stats.laps > 1.0


def test_gps_rate_and_noise():
    sim = simulate(tiny(gps={"rate_hz": 2.0, "walk_sigma_m": 1.5, "white_sigma_m": 0.8}), seed=3, n_frames=60)
    gps = sim.gps
    assert np.all(np.diff(gps.stamps_ns) == 500_000_000)
    assert gps.stamps_ns[0] == sim.stamps_ns[0] and gps.stamps_ns[-1] <= sim.stamps_ns[-1]
    enu = LocalFrame(*sim.geodetic_origin).to_local(gps.lat_deg, gps.lon_deg)
    truth = sim.motion.pose_at((gps.stamps_ns - sim.stamps_ns[0]) * 1e-9)[:, :2]
    err = np.linalg.norm(enu - truth, axis=1)
    assert 0.5 < np.sqrt(np.mean(err ** 2)) < 6.0  # metre-level
    assert np.allclose(enu - truth, sim.gps_error_m, atol=1e-3)
    assert gps.covariance is not None and gps.covariance.shape == (len(gps), 3, 3)


def test_gps_dropouts_remove_fixes():
    sim = simulate(tiny(gps={"dropouts_per_hour": 200.0, "dropout_duration_s": (20.0, 30.0)}), seed=4,
                   n_frames=80)
    gaps = np.diff(sim.gps.stamps_ns) * 1e-9
    assert gaps.max() >= 20.0
    assert len(sim.gps) < 200 * 0.95


def test_round_trip_through_the_moana_reader(small_sequence_dir, small_sequence):
    seq = small_sequence
    sim = simulate(SMALL, seed=0)
    assert len(seq) == len(sim) == 80
    assert np.array_equal(seq.stamps_ns, sim.stamps_ns)
    assert seq.settings.resolution_m == 6.5 and seq.settings.image_size_px == 512
    assert seq.settings.max_range_m == 1664.0 and seq.settings.min_range_m == 75.0
    assert np.array_equal(seq.gps.stamps_ns, sim.gps.stamps_ns)
    assert np.allclose(seq.gps.lat_deg, sim.gps.lat_deg, atol=1e-8)
    assert np.allclose(seq.gps.lon_deg, sim.gps.lon_deg, atol=1e-8)
    assert np.allclose(seq.ground_truth.params, sim.ground_truth.params, atol=1e-3)
    assert seq.geodetic_origin == pytest.approx(sim.geodetic_origin)
    assert seq.metadata["simulator"]["scenario"] == "small_loop"
    assert seq.metadata["simulator"]["seed"] == 0
    assert seq.metadata["simulator"]["revisits"] >= 1
    assert np.array_equal(seq[0].image, sim.render(0))  # PNG is lossless
    assert np.array_equal(seq[79].image, sim.render(79))
    assert (Path(small_sequence_dir) / "data_stamp.csv").read_text().count("X_band_radar") == 80


def test_fixture_sequence_revisits_and_shows_echoes(small_sequence):
    seq = small_sequence
    gt = seq.ground_truth
    d = np.hypot(gt.x[-1] - gt.x[:30], gt.y[-1] - gt.y[:30]).min()
    assert d < 60.0  # the end is back where the sequence started
    lit = [np.count_nonzero(seq[i].image) for i in (0, 40, 79)]
    assert min(lit) > 200


def test_overrides_are_validated():
    cfg = get_scenario("single_island", {"sensor": {"image_size_px": 1024, "resolution_m": 6.5}})
    assert cfg.sensor.image_size_px == 1024 and cfg.sensor.max_range_m == 3328.0
    assert cfg.route == SCENARIOS["single_island"].route
    with pytest.raises(ConfigError, match="sensor.no_such_field"):
        get_scenario("single_island", {"sensor": {"no_such_field": 1}})
    with pytest.raises(ConfigError, match="route.speed_mps"):
        get_scenario("single_island", {"route": {"speed_mps": 20.0}})
    with pytest.raises(ConfigError, match="unknown scenario"):
        get_scenario("atlantis")


def test_simulate_to_folder_refuses_a_non_empty_folder(tmp_path):
    out = tmp_path / "seq"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    with pytest.raises(XpressSlamError, match="not empty"):
        simulate_to_folder("small_loop", out, n_frames=2)
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


def test_cli_simulate_scenarios_and_errors(tmp_path, capsys):
    out = tmp_path / "cli_seq"
    assert main(["simulate", "small_loop", "--out", str(out), "--frames", "4", "--seed", "2", "--preview"]) == 0
    seq = open_sequence(out)
    assert len(seq) == 4
    assert (out / "preview.png").stat().st_size > 10_000
    capsys.readouterr()
    assert main(["simulate", "small_loop", "--out", str(out), "--frames", "4"]) == 1
    err = capsys.readouterr().err
    assert "not empty" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    assert main(["simulate", "atlantis", "--out", str(tmp_path / "x")]) == 1
    assert "unknown scenario" in capsys.readouterr().err
    assert main(["scenarios"]) == 0
    table = capsys.readouterr().out
    assert "single_island" in table and "island_expedition" in table and "canal" in table
    out2 = tmp_path / "small"
    assert main(["simulate", "small_loop", "--out", str(out2), "--frames", "2", "--image-size", "256"]) == 0
    seq2 = open_sequence(out2)
    assert seq2.settings.image_size_px == 256 and seq2.settings.resolution_m == pytest.approx(13.0)


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_preset_routes_stay_at_sea(name):
    from xpress_slam.simulation.route import lap_curve
    from xpress_slam.simulation.world import build_static_world

    cfg = SCENARIOS[name]
    lap = lap_curve(cfg.route)[::4]
    world = build_static_world(cfg.world)
    dist = min(np.min(np.linalg.norm(lap[:, None] - p.outline_m[None], axis=-1)) for p in world.land)
    assert dist > 2 * cfg.route.cross_track_sigma_m, dist  # clear of every shore, even after the drift


def test_cli_config_overrides(tmp_path, capsys):
    out = tmp_path / "rough"
    cfg = Path(__file__).resolve().parents[1] / "configs" / "simulation_rough_sea.yaml"
    assert main(["simulate", "small_loop", "--out", str(out), "--frames", "2", "--config", str(cfg)]) == 0
    meta = open_sequence(out).metadata["simulation_config"]
    assert meta["clutter"]["sea_state"] == 5.0 and meta["clutter"]["rain_cells"] == 3
    assert meta["route"] == SCENARIOS["small_loop"].route.model_dump(mode="json")  # the rest untouched
    bad = tmp_path / "bad.yaml"
    bad.write_text("clutter:\n  sea_sate: 3\n")
    capsys.readouterr()
    assert main(["simulate", "small_loop", "--out", str(tmp_path / "b"), "--config", str(bad)]) == 1
    assert "clutter.sea_sate" in capsys.readouterr().err


def test_scenario_table_matches_the_simulated_route():
    from xpress_slam.simulation.scenarios import scenario_summary

    row = scenario_summary(SMALL)
    sim = simulate(SMALL, seed=0)
    assert row["frames"] == len(sim) == 80
    assert row["route_km"] == pytest.approx(sim.stats.length_m / 1000.0)
    assert row["revisits"] == sim.stats.revisits


def test_single_island_route_is_not_concentric_with_its_island():
    """A loop concentric with a near-round island sees one place all the way round (up to a rotation):
    the single_island route's distance to the island centre must vary by at least +-30 % of its mean."""
    from xpress_slam.simulation.scenarios import true_frame_poses

    cfg = SCENARIOS["single_island"]
    traj, _ = true_frame_poses(cfg, 0)
    r_m = np.linalg.norm(traj.xy - np.asarray(cfg.world.islands[0].center_m), axis=1)
    assert r_m.min() <= 0.7 * r_m.mean() and r_m.max() >= 1.3 * r_m.mean(), (r_m.min(), r_m.mean(), r_m.max())


@pytest.mark.parametrize("moment, row_of_stamp", [("start", 0), ("middle", None), ("end", None)])
def test_spoke_poses_honour_the_stamp_convention(moment, row_of_stamp):
    """The true pose of a frame is the ship's pose at its stamp; spokes are swept from there on (start),
    around it (middle) or up to it (end), one turn in all, clockwise from the bow."""
    from xpress_slam.simulation import simulate
    from xpress_slam.simulation.scenarios import get_scenario

    sim = simulate(get_scenario("small_loop", {"sensor": {"stamp_moment": moment}}), seed=0, n_frames=6)
    n = sim.sensor.n_az
    poses = sim.spoke_poses(3)
    truth = sim.ground_truth.params[3]
    offsets = sim.sensor.spoke_time_turns
    assert offsets.max() - offsets.min() == pytest.approx(1.0 - 1.0 / n)
    assert np.all(np.diff(offsets) > 0)  # clockwise: each bearing later than the one before
    at_stamp = int(np.argmin(np.abs(offsets))) if row_of_stamp is None else row_of_stamp
    assert np.allclose(poses[at_stamp], truth, atol=1e-6 if moment != "end" else 0.05)
    # the first and last spokes are about one turn's sailing apart (8 m/s, 2.5 s)
    sailed = np.hypot(*(poses[-1, :2] - poses[0, :2]))
    assert 0.7 * 8.0 * 2.5 < sailed < 1.3 * 8.0 * 2.5
    assert sim.settings.stamp_moment == moment and sim.metadata["simulator"]["stamp_moment"] == moment


def test_without_intra_scan_motion_every_spoke_is_seen_from_the_stamp_pose():
    from xpress_slam.simulation import simulate
    from xpress_slam.simulation.scenarios import get_scenario

    off = simulate(get_scenario("small_loop", {"sensor": {"intra_scan_motion": False}}), seed=0, n_frames=4)
    on = simulate(get_scenario("small_loop", {"sensor": {"intra_scan_motion": True}}), seed=0, n_frames=4)
    assert not off.settings.intra_scan_motion and on.settings.intra_scan_motion
    pose = off.ground_truth.params[2]
    rng = np.random.default_rng(np.random.SeedSequence(off._frame_root.entropy,
                                                       spawn_key=off._frame_root.spawn_key + (2,)))
    expected = off.sensor.render(pose, off.raster, off.targets_at(2), rng, rain=off.session.rain)
    assert np.array_equal(off.render(2), expected)
    assert not np.array_equal(on.render(2), off.render(2))
