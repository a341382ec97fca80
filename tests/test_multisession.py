"""Multi-session SLAM and relocalisation with known answers (the simulator's true poses).

``small_loop`` and ``small_loop_day2`` sail the same waters on two days (another start, direction,
route offset, sea state; anchored vessels re-drawn): the second session must come out in the first
one's frame where the truth puts it. ``small_loop_twins`` sails waters 7 km away that the first never
sees: it must stay unanchored. All 512 px frames at 6.5 m per pixel, so "a few metres" is about two
pixels here, each turn rendered from one pose as the shared fixture is (``conftest.STILL``; the sessions
as rendered by default are measured in docs/multi_session.md).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from xpress_slam.config import XpressSlamConfig
from xpress_slam.evaluation.trajectory import umeyama_se2
from xpress_slam.geometry import se2_inverse
from xpress_slam.types import Trajectory

from conftest import STILL

PIXEL_M = 6.5
PLACED_WITHIN_M = 2.5 * PIXEL_M


def _simulate(tmp_path_factory, name: str) -> Path:
    from xpress_slam.simulation import simulate_to_folder

    return simulate_to_folder(name, tmp_path_factory.mktemp("sessions") / name, seed=0, overrides=STILL)


@pytest.fixture(scope="module")
def config() -> XpressSlamConfig:
    cfg = XpressSlamConfig()
    cfg.backend.verification_workers = 0  # small runs: no worker process to start
    return cfg


@pytest.fixture(scope="module")
def sessions(tmp_path_factory, small_sequence_dir, config):
    """{name: (folder, sequence, SlamResult, SessionKeyframes)} of the three small sessions."""
    from xpress_slam.datasets import open_sequence
    from xpress_slam.multisession.core import session_keyframes
    from xpress_slam.pipeline import SlamPipeline

    out = {}
    for name in ("small_loop", "small_loop_day2", "small_loop_twins"):
        folder = small_sequence_dir if name == "small_loop" else _simulate(tmp_path_factory, name)
        seq = open_sequence(folder)
        result = SlamPipeline(config).run(seq)
        out[name] = (folder, seq, result, session_keyframes(result, seq, config))
    return out


def _map(sessions, names, config):
    from xpress_slam.multisession.core import MultiSessionMapper

    picked = [sessions[n] for n in names]
    return MultiSessionMapper(config).run([p[2] for p in picked], [p[3] for p in picked], [p[1] for p in picked])


def _error_to_truth(est: Trajectory, truth: Trajectory, first_est: Trajectory, first_truth: Trajectory) -> np.ndarray:
    """Position errors of ``est`` against ``truth`` after the alignment of the FIRST session alone."""
    m = umeyama_se2(first_est.xy, first_truth.xy)
    return np.hypot(*(est.transformed(m).xy - truth.xy).T)


def test_second_session_of_the_same_waters_is_placed_in_the_first_ones_frame(sessions, config):
    ms = _map(sessions, ["small_loop", "small_loop_day2"], config)
    assert ms.anchored == [True, True]
    assert len(ms.accepted) >= config.multi_session.min_loops
    assert all(c.query_session == 1 and c.match_session == 0 for c in ms.candidates)
    first, second = ms.trajectories
    assert first.frame == second.frame == "map"
    t0, t1 = ms.sessions[0].ground_truth, ms.sessions[1].ground_truth
    err = _error_to_truth(second, t1, first, t0)
    assert np.sqrt(np.mean(err ** 2)) < PLACED_WITHIN_M
    # the known offset between the two sessions' start poses (the truth) is recovered
    true_start = se2_inverse(t0.se2()[0]) @ t1.se2()[0]
    est_start = second.se2()[0]
    assert np.hypot(*(est_start[:2, 2] - true_start[:2, 2])) < PLACED_WITHIN_M
    # and the ATE after aligning the first session alone (against GPS) says the same
    assert ms.ate_rmse_m[1] is not None and ms.ate_rmse_m[1] < PLACED_WITHIN_M


def test_session_from_other_waters_stays_unanchored(sessions, config):
    ms = _map(sessions, ["small_loop", "small_loop_twins"], config)
    assert ms.anchored == [True, False]
    assert ms.accepted == []
    assert ms.trajectories[1].frame == "odom:small_loop_twins"
    assert ms.ate_rmse_m[1] is None
    assert "small_loop_twins" in ms.summary()["unanchored"]
    # never placed by guess: its trajectory is its own loop-closed one, untouched
    np.testing.assert_allclose(ms.trajectories[1].xy, ms.sessions[1].optimized.xy)
    assert ms.graph.n_poses == ms.sessions[0].n_frames  # only the anchored session is in the graph


def test_relocalisation_gets_a_first_fix_early_and_stays_close(sessions, config):
    from xpress_slam.multisession.localize import localize

    _, _, map_result, map_kf = sessions["small_loop"]
    _, _, result, kf = sessions["small_loop_day2"]
    loc = localize(map_kf, kf, result.odometry, config)
    assert loc.first_fix_keyframe is not None and loc.first_fix_keyframe <= 6
    assert loc.trajectory.frame == "map"
    truth = result.ground_truth.interpolate(loc.trajectory.stamps_ns)
    # the map frame is small_loop's odometry frame: carry the truth into it through small_loop's start
    to_map = se2_inverse(umeyama_se2(map_result.optimized.xy, map_result.ground_truth.xy))
    err = np.hypot(*(loc.trajectory.xy - truth.transformed(to_map).xy).T)
    assert np.median(err) < PLACED_WITHIN_M
    assert np.max(err) < 2 * PLACED_WITHIN_M


def test_relocalisation_in_other_waters_gets_no_fix(sessions, config):
    from xpress_slam.multisession.localize import localize

    _, _, result, kf = sessions["small_loop_twins"]
    loc = localize(sessions["small_loop"][3], kf, result.odometry, config)
    assert loc.first_fix_keyframe is None and len(loc.trajectory) == 0


def test_keyframes_survive_the_map_file(sessions):
    from xpress_slam.multisession.core import SessionKeyframes

    kf = sessions["small_loop"][3]
    back = SessionKeyframes.from_arrays("map", kf.to_arrays())
    assert len(back) == len(kf)
    np.testing.assert_allclose(back.poses, kf.poses)
    np.testing.assert_allclose(back.keyframes[3].points, kf.keyframes[3].points, atol=1e-3)
    np.testing.assert_array_equal(back.keyframes[3].polar, kf.keyframes[3].polar)
    assert back.descriptors[3].cluster_count == kf.descriptors[3].cluster_count


@pytest.mark.slow
def test_cli_multi_session_run_and_localize(sessions, tmp_path):
    from xpress_slam.cli.app import main

    cfg_file = tmp_path / "cfg.yaml"
    cfg_file.write_text("backend:\n  verification_workers: 0\n")
    a, b = sessions["small_loop"][0], sessions["small_loop_twins"][0]
    out = tmp_path / "results"
    assert main(["run", str(a), str(b), "--out", str(out), "--config", str(cfg_file)]) == 0
    run_dir = out / "small_loop+small_loop_twins" / "run" / "latest"
    for name in ("loops.csv", "graph.g2o", "metrics.json", "sessions.png", "map.npz", "config.yaml", "report.html",
                 "small_loop/optimized.tum", "small_loop/optimized_enu.tum", "small_loop_twins/optimized.tum"):
        assert (run_dir / name).is_file(), name
    # the placed session's tracks in WGS84 lie on its true track; none for the unanchored one
    tracks = {f["properties"]["name"]: np.array(f["geometry"]["coordinates"])
              for f in json.loads((run_dir / "small_loop" / "tracks.geojson").read_text())["features"]}
    assert (run_dir / "small_loop" / "tracks.gpx").is_file()
    assert not (run_dir / "small_loop_twins" / "tracks.geojson").exists()
    lat_m = 111_320.0
    off = (tracks["loop-closed"] - tracks["ground truth"]) * [lat_m * np.cos(np.deg2rad(tracks["GPS"][0, 1])), lat_m]
    assert np.median(np.hypot(off[:, 0], off[:, 1])) < PLACED_WITHIN_M
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["unanchored"] == ["small_loop_twins"]
    assert metrics["inter_session"]["accepted"] == 0
    header = (run_dir / "loops.csv").read_text().splitlines()[0].split(",")
    assert header[:2] == ["query_session", "match_session"]
    report = (run_dir / "report.html").read_text()
    assert "1 of 2 sessions placed" in report and "unanchored: small_loop_twins" in report

    day2 = sessions["small_loop_day2"][0]
    assert main(["localize", str(run_dir), str(day2), "--out", str(out), "--config", str(cfg_file)]) == 0
    loc = json.loads((out / "small_loop_day2" / "localize" / "latest" / "metrics.json").read_text())
    assert loc["first_fix_keyframe"] is not None and loc["first_fix_keyframe"] <= 6
    assert loc["error_median_m"] < PLACED_WITHIN_M
    assert (out / "small_loop_day2" / "localize" / "latest" / "errors.csv").is_file()


@pytest.fixture(scope="module")
def two_session_run(sessions, config, tmp_path_factory):
    """(MultiSessionResult, its run folder) of small_loop + small_loop_day2, and the run folder of small_loop
    written alone: what every session's sub-folder is compared with."""
    from xpress_slam.io.multisession_results import write_multisession_run
    from xpress_slam.io.slam_results import write_slam_run

    ms = _map(sessions, ["small_loop", "small_loop_day2"], config)
    out = tmp_path_factory.mktemp("outputs")
    return ms, write_multisession_run(out, ms, config), write_slam_run(out, sessions["small_loop"][2], config)


def _files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir() if p.is_file()}


def test_each_placed_session_folder_holds_what_a_run_alone_writes_in_the_common_frame(two_session_run):
    from xpress_slam.io.trajectory_files import read_tum

    ms, run, alone = two_session_run
    assert "graph.g2o" in _files(run)  # the one graph of the map, at the top
    for k, name in enumerate(ms.names):
        sub = run / name
        assert _files(alone) - {"graph.g2o"} <= _files(sub), _files(alone) - _files(sub)
        assert "graph.g2o" not in _files(sub)
        # the poses are the joint graph's, in the first session's frame, and in its ENU by its alignment
        placed = ms.trajectories[k]
        np.testing.assert_allclose(read_tum(sub / "optimized.tum").xy, placed.xy, atol=1e-3)
        np.testing.assert_allclose(read_tum(sub / "optimized_enu.tum").xy, placed.transformed(ms.alignment_se2).xy,
                                   atol=1e-3)
        odometry = read_tum(sub / "odometry.tum")  # starts where the session starts in the map
        np.testing.assert_allclose(odometry.xy[0], placed.xy[0], atol=1e-3)
    # the second session's start in the map is the known offset between the two true starts, not its own origin
    t0, t1 = ms.sessions[0].ground_truth, ms.sessions[1].ground_truth
    true_start = (se2_inverse(t0.se2()[0]) @ t1.se2()[0])[:2, 2]
    start = read_tum(run / "small_loop_day2" / "odometry.tum").xy[0]
    assert np.hypot(*(start - true_start)) < PLACED_WITHIN_M < np.hypot(*true_start)
    report = (run / "small_loop_day2" / "report.html").read_text()
    assert "one of the 2 sessions of the multi-session map" in report and "placed in small_loop&#39;s frame" in report


def test_a_placed_sessions_covariances_are_the_maps_with_the_first_session_held(two_session_run):
    from xpress_slam.covariance import position_sigma_m
    from xpress_slam.io.slam_results import read_pose_covariances

    ms, run, _ = two_session_run
    first = position_sigma_m(read_pose_covariances(run / ms.names[0] / "optimized_covariance.csv")[1])
    second = position_sigma_m(read_pose_covariances(run / ms.names[1] / "optimized_covariance.csv")[1])
    assert len(second) == ms.sessions[1].n_frames
    assert first[0] < 0.05  # the map's frame is the first session's first pose
    assert second[0] > 10 * first[0]  # the second session is placed only through the loops


def test_a_session_folders_metrics_are_the_maps_numbers_for_it(two_session_run):
    ms, run, _ = two_session_run
    top = json.loads((run / "metrics.json").read_text())
    for k, name in enumerate(ms.names):
        own = json.loads((run / name / "metrics.json").read_text())
        row = top["sessions"][k]
        assert own["multi_session"]["session"] == name
        assert {key: own["multi_session"][key] for key in row} == row
        assert own["multi_session"]["anchored"] is True and own["multi_session"]["frame"] == "map"
        assert own["optimized"] == top["per_session"][k]["optimized"]  # its single-session metrics, the same
        assert own["n_loops_accepted"] == len(ms.sessions[k].accepted)
        assert own["files"]["map_ply"] == "map.ply" and "graph" not in own["files"]
    in_map = json.loads((run / "small_loop_day2" / "metrics.json").read_text())["multi_session"]["ate_in_map_m"]
    assert in_map == top["sessions"][1]["ate_in_map_m"] == pytest.approx(ms.ate_rmse_m[1])
    assert in_map < PLACED_WITHIN_M


def test_the_second_sessions_map_points_lie_on_the_first_ones(two_session_run):
    """Both sessions see the island and the anchorage: placed by the joint graph, the second session's map
    points lie within a pixel or two of the first session's (nearest neighbour, median); laid by its own
    loop-closed poses, in its own frame whose origin is its start 470 m from the first's, they do not."""
    from scipy.spatial import cKDTree

    from xpress_slam.io.map_files import assemble_map, read_ply

    ms, run, _ = two_session_run
    first, second = (read_ply(run / name / "map.ply") for name in ms.names)
    s = ms.sessions[1]
    np.testing.assert_allclose(second, assemble_map(s.keyframe_points, ms.alignment_se2 @ ms.trajectories[1].se2(),
                                                    s.map_resolution_m), atol=1e-3)
    own_frame = assemble_map(s.keyframe_points, ms.alignment_se2 @ s.optimized.se2(), s.map_resolution_m)
    tree = cKDTree(first)
    assert np.median(tree.query(second)[0]) < 2 * PIXEL_M
    assert np.median(tree.query(own_frame)[0]) > 6 * PIXEL_M


def test_an_unanchored_session_folder_is_in_its_own_frame(sessions, config, tmp_path):
    from xpress_slam.io.map_files import assemble_map, read_ply
    from xpress_slam.io.multisession_results import write_multisession_run
    from xpress_slam.io.trajectory_files import read_tum

    ms = _map(sessions, ["small_loop", "small_loop_twins"], config)
    sub = write_multisession_run(tmp_path, ms, config) / "small_loop_twins"
    s = ms.sessions[1]
    metrics = json.loads((sub / "metrics.json").read_text())
    assert metrics["multi_session"]["anchored"] is False
    assert metrics["multi_session"]["frame"] == "odom:small_loop_twins"
    assert metrics["multi_session"]["ate_in_map_m"] is None
    assert metrics["optimized"]["ate_rmse_m"] == pytest.approx(s.metrics_optimized.ate_rmse_m)  # alone: its own
    files = _files(sub)
    assert {"report.html", "metrics.json", "config.yaml", "loops.csv", "odometry.tum", "optimized.kitti",
            "ground_truth.tum", "map.ply", "map.png", "trajectories.png", "loop_candidates.png"} <= files
    assert not [f for f in files if "_enu" in f or f.startswith(("tracks", "gps_reference")) or f == "map.tif"]
    # never placed by guess: the poses and the map are the session's own, untouched
    np.testing.assert_allclose(read_tum(sub / "optimized.tum").xy, s.optimized.xy, atol=1e-3)
    np.testing.assert_allclose(read_tum(sub / "odometry.tum").xy, s.odometry.xy, atol=1e-3)
    np.testing.assert_allclose(read_ply(sub / "map.ply"),
                               assemble_map(s.keyframe_points, s.optimized.se2(), s.map_resolution_m), atol=1e-3)
    report = (sub / "report.html").read_text()
    assert "unanchored" in report and "own frame (&#39;odom:small_loop_twins&#39;)" in report


def test_localize_needs_a_map_folder(tmp_path, small_sequence_dir, capsys):
    from xpress_slam.cli.app import main

    assert main(["localize", str(tmp_path), str(small_sequence_dir), "--out", str(tmp_path / "o")]) == 1
    assert "map.npz" in capsys.readouterr().err


def test_a_wrong_inter_session_loop_is_rejected_by_set_consistency():
    """Four loops between two straight sessions 40 m apart agree on the offset; a fifth, 60 m off
    (a wrong ICP fit), does not and is rejected."""
    from types import SimpleNamespace

    from xpress_slam.backend.verification import VerificationResult
    from xpress_slam.geometry import relative_pose, se2
    from xpress_slam.multisession.core import InterSessionCandidate, consistent_pair

    n = 100
    stamps = np.arange(n, dtype=np.int64) * 2_500_000_000
    xs = np.arange(n) * 15.0
    a = Trajectory(stamps, xs, np.zeros(n), np.zeros(n))
    b_world = Trajectory(stamps, xs + 7.0, np.full(n, 40.0), np.zeros(n))
    # session b in its own frame: its first pose is its origin
    b = b_world.transformed(se2_inverse(b_world.se2()[0]))
    loops = []
    for k, (fa, fb) in enumerate([(10, 10), (30, 30), (50, 50), (70, 70), (90, 90)]):
        rel = relative_pose(a.se2()[fa], b_world.se2()[fb])
        if k == 2:
            rel = rel @ se2(60.0, 0.0, 0.0)
        loops.append(InterSessionCandidate(fb, fa, 0, 0.9, VerificationResult(True, "verified", relative=rel,
                                                                              gate="verified"), 1, 0))
    consistent_pair(loops, SimpleNamespace(optimized=b), SimpleNamespace(optimized=a), XpressSlamConfig())
    assert [c.accepted for c in loops] == [True, True, False, True, True]
    assert loops[2].result.gate == "inconsistent"


# -- inter-session retrieval from shifted query centres (xpress.query_shifts) -----------------------

SIZE_PX, RES_M = 512, 6.5


def _place(seed: int, n: int = 12) -> np.ndarray:
    """Ellipses (xc, yc, a, b, theta) of a made-up place, all well inside the image."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(40, 200, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    c = (SIZE_PX - 1) / 2.0
    return np.stack([c + r * np.cos(phi), c + r * np.sin(phi), rng.uniform(6, 20, n), rng.uniform(2, 6, n),
                     rng.uniform(-np.pi, np.pi, n)], axis=1)


def _descriptor(ellipses: np.ndarray, cfg):
    from xpress_slam.place_recognition.xpress import XpressDescriptor, ellipse_histogram

    return XpressDescriptor(ellipse_histogram(ellipses, SIZE_PX, cfg), len(ellipses), ellipses, SIZE_PX, RES_M)


def _seen_from(ellipses: np.ndarray, offset_px: np.ndarray) -> np.ndarray:
    """The same ellipses in the image of a ship moved by offset_px (x, y): centres move the other way."""
    out = ellipses.copy()
    out[:, :2] -= offset_px
    return out


def _shift_config(**kw):
    from xpress_slam.place_recognition.config import XpressConfig

    return XpressConfig(query_shifts=True, **kw)


def _shifts(penalty_per_100m: float = 0.0):
    from xpress_slam.place_recognition.xpress import QueryShifts

    return QueryShifts(radii_m=(39.0, 78.0), directions=8, penalty_per_100m=penalty_per_100m)


def test_a_query_shifted_by_a_known_offset_matches_its_unshifted_self_best_at_that_shift():
    """The place seen from 78 m east (12 px, the second ring's first centre) is found with cosine 1
    at exactly that centre; from the own ship alone it scores clearly lower."""
    from xpress_slam.place_recognition.base import l2_normalize
    from xpress_slam.place_recognition.xpress import XpressRecognizer, query_shift_offsets_px

    cfg = _shift_config()
    place = _place(0)
    offsets = query_shift_offsets_px(_shifts(), RES_M)
    assert offsets.shape == (17, 2) and np.allclose(offsets[0], 0) and np.allclose(offsets[9], [12.0, 0.0])
    seen = _descriptor(_seen_from(place, offsets[9]), cfg)  # the database frame: the ship 78 m east
    rec = XpressRecognizer(cfg, _shifts())
    cos = rec.query_vectors(_descriptor(place, cfg))[0] @ l2_normalize(seen.histogram)
    assert int(np.argmax(cos)) == 9 and cos[9] > 0.999
    assert cos[0] < 0.95
    rec.add(0, seen)
    for k in range(1, 6):
        rec.add(k, _descriptor(_place(k), cfg))
    top = rec.query(_descriptor(place, cfg), k=3)
    assert top[0].frame_id == 0 and top[0].score > 0.999


def test_shifted_queries_keep_xpress_rotation_invariant():
    """The query image turned by 90 deg (the ring's centres turn onto each other) scores the same best
    cosine against the place seen from a shifted centre."""
    from xpress_slam.place_recognition.base import l2_normalize
    from xpress_slam.place_recognition.xpress import XpressRecognizer, query_shift_offsets_px

    cfg = _shift_config()
    place = _place(1)
    c = (SIZE_PX - 1) / 2.0
    turned = place.copy()
    turned[:, 0], turned[:, 1] = c - (place[:, 1] - c), c + (place[:, 0] - c)
    turned[:, 4] = place[:, 4] + np.pi / 2
    seen = l2_normalize(_descriptor(_seen_from(place, query_shift_offsets_px(_shifts(), RES_M)[3]), cfg).histogram)
    rec = XpressRecognizer(cfg, _shifts())
    best = (rec.query_vectors(_descriptor(place, cfg))[0] @ seen).max()
    best_turned = (rec.query_vectors(_descriptor(turned, cfg))[0] @ seen).max()
    assert best > 0.999 and best_turned > 0.99


def test_shifted_query_top_k_is_the_best_cosine_over_the_shifts():
    """The merged per-shift searches give exactly the brute-force top-k of the best over the shifts of
    cosine minus the shift's penalty (0.2 per 100 m here: 0.078 on the first ring, 0.156 on the second)."""
    from xpress_slam.place_recognition.base import l2_normalize
    from xpress_slam.place_recognition.xpress import XpressRecognizer

    cfg = _shift_config(cluster_count_tolerance=100)
    rec = XpressRecognizer(cfg, _shifts(penalty_per_100m=0.2))
    db = [_descriptor(_seen_from(_place(k), np.array([k % 5 - 2.0, k % 3 - 1.0]) * 6), cfg) for k in range(40)]
    for k, d in enumerate(db):
        rec.add(k, d)
    query = _descriptor(_place(3), cfg)
    vectors, penalty = rec.query_vectors(query)
    assert np.allclose(penalty, [0.0] + [0.078] * 8 + [0.156] * 8)
    score = (vectors @ np.array([l2_normalize(d.histogram) for d in db]).T - penalty[:, None]).max(axis=0)
    top = rec.query(query, k=5)
    assert [m.frame_id for m in top] == list(np.argsort(-score, kind="stable")[:5])
    assert np.allclose([m.score for m in top], np.sort(score)[::-1][:5], atol=1e-5)


def test_shifted_queries_are_off_within_a_session_and_on_between_sessions():
    from xpress_slam.multisession.config import inter_session_place_recognition
    from xpress_slam.place_recognition.xpress import XpressRecognizer

    cfg = XpressSlamConfig()
    assert not cfg.place_recognition.xpress.query_shifts
    place = _descriptor(_place(0), cfg.place_recognition.xpress)
    own_ship_only = XpressRecognizer(cfg.place_recognition).query_vectors(place)
    assert own_ship_only[0].shape[0] == 1
    assert inter_session_place_recognition(cfg).xpress.query_shifts
    cfg.multi_session.shifted_queries = False
    assert inter_session_place_recognition(cfg) is cfg.place_recognition


def _straight_pair(offset_m: float, bent: int, scale: float = 1.0):
    """Two straight sessions 40 m apart (b's odometry stretched by ``scale``: drift) and five true loops
    between them, loop ``bent`` moved ``offset_m`` sideways (a wrong ICP fit)."""
    from types import SimpleNamespace

    from xpress_slam.backend.verification import VerificationResult
    from xpress_slam.geometry import relative_pose, se2
    from xpress_slam.multisession.core import InterSessionCandidate

    n = 100
    stamps = np.arange(n, dtype=np.int64) * 2_500_000_000
    xs = np.arange(n) * 15.0
    a = Trajectory(stamps, xs, np.zeros(n), np.zeros(n))
    b_world = Trajectory(stamps, xs + 7.0, np.full(n, 40.0), np.zeros(n))
    b_own = Trajectory(stamps, (xs - xs[0]) * scale, np.zeros(n), np.zeros(n))  # b's own (drifting) frame
    loops = []
    for k, f in enumerate([10, 30, 50, 70, 90]):
        rel = relative_pose(a.se2()[f], b_world.se2()[f])
        if k == bent:
            rel = rel @ se2(0.0, offset_m, 0.0)
        loops.append(InterSessionCandidate(f, f, 0, 0.9, VerificationResult(True, "verified", relative=rel,
                                                                            gate="verified"), 1, 0))
    return loops, SimpleNamespace(optimized=b_own), SimpleNamespace(optimized=a)


def test_a_loop_that_places_the_session_elsewhere_is_rejected_by_the_transform_check():
    """A loop 14 m off (within what PCM's noise model lets through) puts the second session 14 m
    from where the four others agree to put it: rejected; the four are kept."""
    from xpress_slam.multisession.core import agreeing_pair, consistent_pair

    cfg = XpressSlamConfig()
    loops, b, a = _straight_pair(14.0, bent=2)
    consistent_pair(loops, b, a, cfg)
    assert all(c.accepted for c in loops)  # PCM alone keeps it
    assert agreeing_pair(loops, b, a, cfg) == [0, 1, 3, 4]
    assert [c.accepted for c in loops] == [True, True, False, True, True]
    assert loops[2].result.gate == "transform" and "14.0 m" in loops[2].result.reason


def test_true_loops_through_a_drifting_session_agree():
    """Session b's odometry stretched by 0.8 % (9.6 m over the 1.2 km between the outer loops): within
    the tolerance that grows with the path between loops, all five true loops are kept; with the check
    off nothing is rejected either."""
    from xpress_slam.multisession.core import agreeing_pair

    cfg = XpressSlamConfig()
    loops, b, a = _straight_pair(0.0, bent=-1, scale=1.008)
    assert agreeing_pair(loops, b, a, cfg) == [0, 1, 2, 3, 4]
    cfg.multi_session.transform_tolerance_m = None
    loops, b, a = _straight_pair(14.0, bent=2)
    assert agreeing_pair(loops, b, a, cfg) is None and all(c.accepted for c in loops)


def test_too_few_inter_session_loops_say_the_same_everywhere(sessions, config, caplog):
    """Issue 28 item 14: the log said '1 of 86 inter-session loops verified and consistent' where the table said
    '0 accepted of 86', and the report's reason column said 'only'."""
    from xpress_slam.io.report import reason_tally

    strict = config.model_copy(deep=True)
    strict.multi_session.min_loops = 10_000  # more than any pair has: every verified loop is too few
    with caplog.at_level("INFO", logger="xpress_slam.multisession.core"):
        ms = _map(sessions, ["small_loop", "small_loop_day2"], strict)
    assert ms.accepted == []
    n = len(ms.candidates)
    assert f"small_loop_day2 -> small_loop: 0 of {n} candidates accepted" in caplog.text
    too_few = [c for c in ms.candidates if c.result.gate == "too few"]
    assert too_few, "the pair had verified loops to refuse"
    kinds = {r for d, r, _ in reason_tally(ms.candidates)}
    assert "too few consistent loops between the two sessions" in kinds and "only" not in kinds
