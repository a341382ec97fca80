"""Trajectory metrics with known answers, GPS association with gaps, evo cross-check, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from xpress_slam.datasets.moana import MoanaWriter
from xpress_slam.errors import DataError
from xpress_slam.evaluation import EvaluationConfig, evaluate_against_reference, evaluate_trajectory, gps_reference
from xpress_slam.evaluation.trajectory import EvaluationError, local_rotation_offsets, umeyama_se2
from xpress_slam.geodesy import LocalFrame
from xpress_slam.geometry import se2
from xpress_slam.io.results import write_trajectory
from xpress_slam.io.trajectory_files import read_tum
from xpress_slam.types import GpsTrack, RadarSettings, Trajectory

T0 = 1_690_000_000_000_000_000
TURN_NS = 2_500_000_000
ORIGIN = (35.06, 129.06)


def loop_trajectory(n: int = 240, step_m: float = 15.0) -> Trajectory:
    """A rounded route: straight legs and turns, yaw = direction of travel."""
    yaw_rate = np.where((np.arange(n) // 30) % 2 == 1, np.deg2rad(6.0), 0.0)
    poses = [se2(0.0, 0.0, 0.2)]
    for k in range(1, n):
        poses.append(poses[-1] @ se2(step_m, 0.0, yaw_rate[k]))
    return Trajectory.from_matrices(T0 + np.arange(n, dtype=np.int64) * TURN_NS, np.array(poses), frame="enu")


def as_gps(traj: Trajectory, origin=ORIGIN) -> GpsTrack:
    lat, lon = LocalFrame(*origin).to_geodetic(traj.x, traj.y)
    return GpsTrack(traj.stamps_ns, lat, lon, np.zeros(len(traj)))


def test_rigid_offset_and_rotation_give_zero_error_under_both_alignments():
    ref = loop_trajectory()
    move = se2(250.0, -120.0, np.deg2rad(37.0))
    est = ref.transformed(move)
    m = evaluate_trajectory(est, as_gps(ref), ORIGIN)
    for name in ("umeyama", "first"):
        assert m.ate_by_alignment[name]["rmse_m"] < 1e-4, name
    assert np.allclose(m.alignment_se2["umeyama"] @ move, np.eye(3), atol=1e-6)
    assert m.drift_pct < 1e-4 and m.drift_deg_per_100m < 1e-4
    assert m.n_frames_used == len(ref) and m.n_frames_without_gps == 0


def test_known_lateral_offset_gives_known_ate():
    n, d = 80, 3.0
    x = np.arange(n) * 15.0
    sign = np.tile([1.0, -1.0, -1.0, 1.0], n // 4)  # sum(x * sign) = 0: the best alignment is identity
    ref = Trajectory(T0 + np.arange(n) * TURN_NS, x, np.zeros(n), np.zeros(n))
    est = Trajectory(ref.stamps_ns, x, d * sign, np.zeros(n))
    m = evaluate_against_reference(est, ref, reference_has_heading=True)
    assert m.ate_rmse_m == pytest.approx(d, abs=1e-9)
    assert m.ate_mean_m == pytest.approx(d, abs=1e-9) and m.ate_max_m == pytest.approx(d, abs=1e-9)
    assert np.allclose(m.alignment_se2["umeyama"], np.eye(3), atol=1e-12)
    # first-pose alignment pins the first pose: the offsets double on every other pair
    assert m.ate_by_alignment["first"]["max_m"] > d


def test_known_heading_drift_is_measured():
    """A heading error of 1 deg per 100 m on a straight route: known deg/100 m and known % per segment."""
    n, step = 300, 15.0
    k_rad = np.deg2rad(1.0) / 100.0 * step  # heading error added per step
    ref_m = [se2(0.0, 0.0, 0.0)]
    est_m = [se2(0.0, 0.0, 0.0)]
    for _ in range(n - 1):
        ref_m.append(ref_m[-1] @ se2(step, 0.0, 0.0))
        est_m.append(est_m[-1] @ se2(0.0, 0.0, k_rad) @ se2(step, 0.0, 0.0))
    stamps = T0 + np.arange(n, dtype=np.int64) * TURN_NS
    ref = Trajectory.from_matrices(stamps, np.array(ref_m))
    est = Trajectory.from_matrices(stamps, np.array(est_m))
    cfg = EvaluationConfig(segment_lengths_m=[150.0, 600.0])
    m = evaluate_against_reference(est, ref, cfg, reference_has_heading=True)
    for seg in m.segments:
        steps = int(round(seg.length_m / step))
        # in the start frame the estimate's steps turn by k, 2k, ... while the reference's do not
        err = np.abs(np.sum(step * np.exp(1j * k_rad * np.arange(1, steps + 1))) - steps * step)
        assert seg.drift_pct == pytest.approx(err / seg.length_m * 100.0, rel=1e-6)
        assert seg.drift_deg_per_100m == pytest.approx(1.0, rel=1e-6)
    # against GPS (no heading) the local-fit orientation gives the same drift away from the ends
    m_gps = evaluate_trajectory(est.transformed(se2(30.0, 40.0, 0.5)), as_gps(ref), ORIGIN, cfg)
    for seg_gps, seg in zip(m_gps.segments, m.segments):
        assert seg_gps.drift_deg_per_100m == pytest.approx(1.0, rel=0.05)
        assert seg_gps.drift_pct == pytest.approx(seg.drift_pct, rel=0.15)


def test_local_rotation_offsets_recover_a_global_rotation():
    ref = loop_trajectory()
    est = ref.transformed(se2(10.0, 5.0, -0.3))
    theta = local_rotation_offsets(est.xy, ref.xy, ref.path_length_m(), 200.0)
    assert np.allclose(theta, 0.3, atol=1e-9)


def test_umeyama_never_mirrors_and_needs_two_poses():
    p = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]])
    q = p * np.array([1.0, -1.0]) + np.array([0.0, 1.0])
    m = umeyama_se2(p, q)
    assert np.isclose(np.linalg.det(m[:2, :2]), 1.0)
    with pytest.raises(EvaluationError):
        umeyama_se2(p[:1], q[:1])


def test_gps_gaps_are_excluded_and_counted_origin_defaults_to_first_fix():
    truth = loop_trajectory(n=60)
    t_fix = np.arange(truth.stamps_ns[0], truth.stamps_ns[-1] + 1, 500_000_000, dtype=np.int64)  # 2 Hz
    fixes = truth.interpolate(t_fix)
    gap = (t_fix > truth.stamps_ns[20]) & (t_fix < truth.stamps_ns[30])  # ~25 s without fixes
    gps = as_gps(fixes.subset(~gap))
    cfg = EvaluationConfig()
    ref = gps_reference(gps, None, truth.stamps_ns, cfg)
    used = np.isin(truth.stamps_ns, ref.stamps_ns)
    assert not used[21:30].any() and used[:21].all() and used[30:].all()
    # origin None = the first fix; positions are the truth's relative to it (straight-line interpolation)
    expect = truth.xy[used] - fixes.xy[0]
    assert np.abs(ref.xy - expect).max() < 0.5
    m = evaluate_trajectory(truth, gps, None, cfg)
    assert m.n_frames_without_gps == 9 and m.n_frames_used == 51
    assert m.ate_rmse_m < 0.5
    with pytest.raises(EvaluationError, match="GPS"):
        evaluate_trajectory(truth.subset(slice(22, 28)), gps, None, cfg)


def test_our_ate_equals_evo_on_the_files_we_wrote(tmp_path):
    from evo.core import metrics as evo_metrics
    from evo.core import sync
    from evo.tools import file_interface

    rng = np.random.default_rng(3)
    ref = loop_trajectory()
    noisy = Trajectory(ref.stamps_ns, ref.x + rng.normal(0, 4.0, len(ref)), ref.y + rng.normal(0, 4.0, len(ref)),
                       ref.yaw + rng.normal(0, 0.01, len(ref)))
    est = noisy.transformed(se2(-300.0, 80.0, 1.1))
    m = evaluate_against_reference(est, ref)
    write_trajectory(tmp_path, "est", est)
    write_trajectory(tmp_path, "ref", ref)
    e_evo = file_interface.read_tum_trajectory_file(str(tmp_path / "est.tum"))
    r_evo = file_interface.read_tum_trajectory_file(str(tmp_path / "ref.tum"))
    r_evo, e_evo = sync.associate_trajectories(r_evo, e_evo)
    e_evo.align(r_evo, correct_scale=False)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((r_evo, e_evo))
    stats = ape.get_all_statistics()
    assert stats["rmse"] == pytest.approx(m.ate_rmse_m, abs=1e-6)
    assert stats["mean"] == pytest.approx(m.ate_mean_m, abs=1e-6)
    assert stats["max"] == pytest.approx(m.ate_max_m, abs=1e-6)
    # and on the trajectories read back from those files, to rounding of the arithmetic
    m_files = evaluate_against_reference(read_tum(tmp_path / "est.tum"), read_tum(tmp_path / "ref.tum"))
    assert stats["rmse"] == pytest.approx(m_files.ate_rmse_m, abs=1e-9)


def test_to_dict_is_json_ready():
    ref = loop_trajectory(n=40)
    m = evaluate_against_reference(ref.transformed(se2(1.0, 2.0, 0.1)), ref,
                                   EvaluationConfig(segment_lengths_m=[100.0, 5000.0]))
    data = json.loads(json.dumps(m.to_dict()))
    assert data["segments"][1]["n_segments"] == 0 and data["segments"][1]["drift_pct"] is None
    assert set(data["ate_by_alignment"]) == {"umeyama", "first"}


def _sequence_with_gps(root, truth: Trajectory):
    w = MoanaWriter(root)
    for t in truth.stamps_ns[:3]:
        w.add_frame(int(t), np.zeros((64, 64), np.uint8))
    w.finish(RadarSettings(resolution_m=4.0, max_range_m=128.0, min_range_m=0.0, image_size_px=64),
             gps=as_gps(truth), geodetic_origin=ORIGIN)
    return root


def test_cli_evaluate_any_tum_and_bad_files(tmp_path, capsys):
    from xpress_slam.cli.app import main

    truth = loop_trajectory(n=100)
    seq = _sequence_with_gps(tmp_path / "seq", truth)
    est = truth.transformed(se2(5.0, 5.0, 0.2))
    write_trajectory(tmp_path, "est", est)
    out_json = tmp_path / "m.json"
    assert main(["evaluate", str(tmp_path / "est.tum"), "--gps", str(seq), "--align", "first",
                 "--json", str(out_json)]) == 0
    data = json.loads(out_json.read_text())["evaluation"]["gps"]
    assert data["alignment"] == "first" and data["ate_rmse_m"] < 1e-3
    bad = tmp_path / "bad.tum"
    bad.write_text("1.0 0 0 0 0 0 0 1\n2.0 1 0 0 0 0 1\n")
    capsys.readouterr()
    assert main(["evaluate", str(bad), "--gps", str(seq)]) == 1
    err = capsys.readouterr().err
    assert "bad.tum:2" in err.replace("\n", "") and "fields" in err
    with pytest.raises(DataError, match="bad.tum:2"):
        read_tum(bad)


def test_evaluate_run_scores_every_trajectory_against_one_gps_reference_and_the_truth():
    from xpress_slam.evaluation.trajectory import evaluate_run

    truth = loop_trajectory(60)
    moved = truth.transformed(se2(40.0, -10.0, np.deg2rad(20.0)))
    bent = Trajectory(truth.stamps_ns, truth.x, truth.y + 0.05 * np.arange(60) ** 1.5, truth.yaw)
    ev = evaluate_run({"moved": moved, "bent": bent}, as_gps(truth), ORIGIN, truth)
    assert ev.notes == [] and ev.geodetic_origin == ORIGIN
    assert len(ev.gps_reference) == 60 and np.allclose(ev.gps_reference.xy, truth.xy, atol=1e-3)
    assert ev.gps["moved"].ate_rmse_m < 1e-3 and ev.gps["bent"].ate_rmse_m > 1.0
    assert ev.truth["moved"].ate_rmse_m < 1e-6
    assert ev.truth["bent"].ate_rmse_m == pytest.approx(ev.gps["bent"].ate_rmse_m, rel=1e-3)
    for m in ev.gps.values():  # one reference for all, the GPS at the radar stamps
        np.testing.assert_array_equal(m.reference.xy, ev.gps_reference.xy)


def test_evaluate_run_turns_a_missing_or_useless_gps_into_a_note():
    from xpress_slam.evaluation.trajectory import evaluate_run

    est = loop_trajectory(20)
    none = evaluate_run({"odometry": est}, None, None)
    assert none.gps == {} and none.gps_reference is None and none.notes == ["no GPS: trajectories not evaluated"]
    later = GpsTrack(est.stamps_ns + 10**12, *LocalFrame(*ORIGIN).to_geodetic(est.x, est.y), np.zeros(20))
    failed = evaluate_run({"odometry": est}, later, ORIGIN)
    assert failed.gps == {} and failed.gps_error.startswith("evaluation against GPS failed: only 0 of 20 frames")
    assert failed.notes == [failed.gps_error] and failed.geodetic_origin == ORIGIN


def test_gps_at_stamps_and_position_errors_mark_the_stamps_without_a_fix():
    from xpress_slam.evaluation.trajectory import gps_at_stamps, position_errors

    truth = loop_trajectory(10)
    gps = as_gps(truth.subset(np.r_[0:4, 7:10]))  # fixes 4-6 missing: a 4-turn (10 s) gap
    xy, valid = gps_at_stamps(gps, ORIGIN, truth.stamps_ns, max_gap_s=5.0)
    assert valid.tolist() == [True] * 4 + [False] * 3 + [True] * 3
    assert np.isnan(xy[~valid]).all() and np.allclose(xy[valid], truth.xy[valid], atol=1e-3)
    ref = gps_reference(gps, ORIGIN, truth.stamps_ns, EvaluationConfig())
    shifted = Trajectory(truth.stamps_ns, truth.x + 3.0, truth.y + 4.0, truth.yaw)
    err = position_errors(shifted, ref)
    assert np.isnan(err[4:7]).all() and np.allclose(err[valid], 5.0, atol=1e-3)
