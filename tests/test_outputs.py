"""What a run folder holds, checked against known answers: evo reads every KITTI/TUM pair and gets our
ATE; the GeoJSON/GPX tracks lie on the GPS fixes; the map puts a point seen twice at one place and the
GeoTIFF pixel of a point maps back to it; report.html is one self-contained page with a plain verdict."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
from itertools import combinations
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from xpress_slam.config import load_config
from xpress_slam.datasets import open_sequence
from xpress_slam.io.report import reason_kind, reason_tally, slam_verdict, write_batch_report
from xpress_slam.io.slam_results import write_slam_run
from xpress_slam.io.tables import csv_cell, fmt, write_table
from xpress_slam.pipeline import SlamPipeline

REPO = Path(__file__).resolve().parents[1]
SMALL = yaml.safe_load((REPO / "configs" / "slam_small.yaml").read_text())


@pytest.fixture(scope="module")
def slam_run(small_slam, tmp_path_factory):
    cfg, result = small_slam  # the shared run (conftest)
    run_dir = write_slam_run(tmp_path_factory.mktemp("out"), result, cfg)
    return result, run_dir


def test_run_folder_holds_report_tracks_map_and_truth(slam_run):
    _, run = slam_run
    for name in ("report.html", "tracks.geojson", "tracks.gpx", "map.ply", "map.png", "map.tif",
                 "ground_truth.tum", "ground_truth.kitti", "optimized.kitti", "gps_reference.kitti"):
        assert (run / name).is_file(), name


def _rows(path: Path) -> int:
    return sum(1 for line in path.read_text().splitlines() if line.strip())


def test_every_kitti_file_holds_the_same_frames(slam_run):
    result, run = slam_run
    kitti = sorted(run.glob("*.kitti"))
    assert len(kitti) >= 7
    counts = {p.name: _rows(p) for p in kitti}
    times = {p.name: np.loadtxt(p) for p in run.glob("*_times.txt")}
    assert len(set(counts.values())) == 1, counts
    first = next(iter(times.values()))
    assert all(np.array_equal(t, first) for t in times.values())
    # the GPS starts after the first radar frame: the TUM estimate has every frame, KITTI the common ones
    assert _rows(run / "optimized.tum") == result.n_frames >= counts["optimized.kitti"]


def _evo_ape(ref, est, correct_scale=False) -> float:
    from evo.core import metrics

    est.align(ref, correct_scale=correct_scale)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    return float(ape.get_statistic(metrics.StatisticsType.rmse))


def test_evo_reads_every_pair_and_gets_our_ate(slam_run):
    from evo.core import sync
    from evo.tools import file_interface

    result, run = slam_run
    kitti = sorted(run.glob("*.kitti"))
    for a, b in combinations(kitti, 2):  # every pair aligns row by row
        ref, est = (file_interface.read_kitti_poses_file(str(p)) for p in (a, b))
        assert ref.num_poses == est.num_poses
        assert math.isfinite(_evo_ape(ref, est))
    tum = sorted(run.glob("*.tum"))
    for a, b in combinations(tum, 2):  # evo pairs TUM files by stamp
        ref, est = (file_interface.read_tum_trajectory_file(str(p)) for p in (a, b))
        ref, est = sync.associate_trajectories(ref, est, max_diff=0.01)
        assert ref.num_poses >= result.n_frames - 5
        assert math.isfinite(_evo_ape(ref, est))
    ours = result.metrics_optimized.ate_by_alignment["umeyama"]["rmse_m"]
    ref = file_interface.read_kitti_poses_file(str(run / "gps_reference.kitti"))
    est = file_interface.read_kitti_poses_file(str(run / "optimized.kitti"))
    assert _evo_ape(ref, est) == pytest.approx(ours, abs=1e-3)


def _evo_cli(name: str) -> str | None:
    exe = Path(sys.executable).with_name(name)
    return str(exe) if exe.is_file() else shutil.which(name)


@pytest.mark.parametrize("kind, ref, est", [("kitti", "gps_reference.kitti", "odometry.kitti"),
                                            ("tum", "gps_reference.tum", "optimized.tum")])
def test_evo_ape_command_line_runs_on_the_pairs(slam_run, kind, ref, est):
    exe = _evo_cli("evo_ape")
    if exe is None:
        pytest.skip("evo_ape is not installed (the test extra installs it)")
    _, run = slam_run
    env = {**os.environ, "MPLBACKEND": "Agg", "HOME": str(run.parent)}  # evo writes its settings in HOME
    proc = subprocess.run([exe, kind, str(run / ref), str(run / est), "-a"], capture_output=True, text=True,
                          env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr + proc.stdout
    assert "rmse" in proc.stdout


def test_tracks_lie_on_the_gps_fixes(slam_run, small_sequence):
    import gpxpy

    result, run = slam_run
    data = json.loads((run / "tracks.geojson").read_text())
    tracks = {f["properties"]["name"]: np.array(f["geometry"]["coordinates"]) for f in data["features"]}
    assert {"GPS", "odometry", "loop-closed", "ground truth"} <= set(tracks)
    gps = small_sequence.gps
    stamps = result.metrics_optimized.reference.stamps_ns
    lat = np.interp(stamps, gps.stamps_ns, gps.lat_deg)
    lon = np.interp(stamps, gps.stamps_ns, gps.lon_deg)
    lonlat = tracks["GPS"]
    assert len(lonlat) == len(stamps)
    np.testing.assert_allclose(lonlat[:, 0], lon, atol=2e-6)  # [lon, lat] order; 2e-6 deg ~ 0.2 m
    np.testing.assert_allclose(lonlat[:, 1], lat, atol=2e-6)
    with (run / "tracks.gpx").open() as fh:
        gpx = gpxpy.parse(fh)
    names = [t.name for t in gpx.tracks]
    assert names == list(tracks)
    points = gpx.tracks[names.index("loop-closed")].segments[0].points
    assert len(points) == result.n_frames
    assert points[0].time.timestamp() == pytest.approx(result.optimized.stamps_ns[0] * 1e-9, abs=1e-3)


def test_pose_covariances_are_written_in_the_optimized_frame(slam_run):
    from xpress_slam.covariance import covariance_to_world, position_sigma_m
    from xpress_slam.io.slam_results import read_pose_covariances

    result, run = slam_run
    assert (run / "optimized_covariance.csv").read_text().splitlines()[0] == "stamp_ns,xx,xy,yy,xt,yt,tt"
    stamps, cov = read_pose_covariances(run / "optimized_covariance.csv")
    tum = np.loadtxt(run / "optimized.tum")
    np.testing.assert_allclose(stamps * 1e-9, tum[:, 0], atol=1e-6)
    expected = covariance_to_world(result.optimization.covariances, result.optimized.se2())
    np.testing.assert_allclose(cov, expected, rtol=1e-6, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    sigma = position_sigma_m(cov)
    assert sigma[0] < 0.05 and sigma[-1] > sigma[0]  # the first pose is held, the others are not
    data = json.loads((run / "tracks.geojson").read_text())
    closed = next(f for f in data["features"] if f["properties"]["name"] == "loop-closed")
    assert len(closed["properties"]["sigma_m"]) == len(closed["geometry"]["coordinates"])
    np.testing.assert_allclose(closed["properties"]["sigma_m"], sigma, atol=1e-3)


def test_map_places_a_point_seen_twice_at_one_place(tmp_path):
    from xpress_slam.geometry import se2, transform_points
    from xpress_slam.io.map_files import assemble_map, read_ply, write_ply

    world = np.array([[300.0, -120.0]])
    poses = np.stack([se2(0.0, 0.0, 0.0), se2(100.0, 50.0, np.pi / 3)])
    seen = {k: transform_points(np.linalg.inv(poses[k]), world) for k in range(2)}  # in each vessel frame
    points = assemble_map(seen, poses, voxel_m=2.0)
    np.testing.assert_allclose(points, world, atol=1e-9)
    np.testing.assert_allclose(read_ply(write_ply(tmp_path / "m.ply", points)), world, atol=1e-3)


def test_geotiff_pixel_maps_back_to_its_point(tmp_path):
    import rasterio

    from xpress_slam.geodesy import LocalFrame
    from xpress_slam.io.map_files import write_geotiff

    points = np.array([[0.0, 0.0]] * 5 + [[412.3, -207.9]])
    origin = (35.0, 129.0)
    path = write_geotiff(tmp_path / "m.tif", points, origin, cell_m=5.0)
    with rasterio.open(path) as src:
        band = src.read(1)
        row, col = np.unravel_index(np.argmax(band), band.shape)  # the cell with 5 points
        x, y = src.xy(row, col)
        assert math.hypot(x - 0.0, y - 0.0) <= 5.0 * math.sqrt(0.5) + 1e-9
        row2, col2 = src.index(412.3, -207.9)
        assert band[row2, col2] > 0
        assert np.count_nonzero(band) == 2
        frame = LocalFrame(*origin)
        lat, lon = frame.to_geodetic(np.array([x]), np.array([y]))
        assert lat[0] == pytest.approx(origin[0], abs=1e-4) and lon[0] == pytest.approx(origin[1], abs=1e-4)
        assert "aeqd" in src.crs.to_proj4()


def test_report_is_one_self_contained_page_with_a_verdict(slam_run):
    result, run = slam_run
    html = (run / "report.html").read_text()
    assert slam_verdict(result).split(" with ")[0].replace(">", "&gt;") in html
    assert html.count('src="data:image/png;base64,') >= 3
    assert not re.findall(r'src="(?!data:)', html)  # nothing loaded from elsewhere
    assert "Loop decisions by reason" in html and "Effective configuration" in html
    assert "recent_window_frames: 30" in html


def _cand(decision: str, reason: str):
    return SimpleNamespace(accepted=decision == "accepted", result=SimpleNamespace(decision=decision, reason=reason))


def test_reason_kinds_are_whole_reasons_without_numbers():
    assert reason_kind("too far apart: 50 m > 40 m") == "too far apart"
    assert reason_kind("overlap 0.47 < 0.50") == "overlap"
    assert reason_kind("coarse overlap 0.31 < 0.50") == "coarse overlap"
    assert reason_kind("implausible: moves 80 m > 31 m") == "implausible"
    assert reason_kind("verified, consistent within 3 m") == "verified, consistent"
    assert reason_kind("too few points") == "too few points"
    tally = reason_tally([_cand("rejected", "overlap 0.4 < 0.5"), _cand("rejected", "overlap 0.3 < 0.5"),
                          _cand("rejected", "too far apart: 50 m > 40 m")])
    assert tally == [("rejected", "overlap", 2), ("rejected", "too far apart", 1)]


def _result(before, after, cands, wrong=0):
    m = (lambda v: SimpleNamespace(ate_rmse_m=v)) if before is not None else (lambda v: None)
    return SimpleNamespace(accepted=[c for c in cands if c.accepted], candidates=cands, n_keyframes=10,
                           metrics_odometry=m(before), metrics_optimized=m(after), n_wrong_loops=wrong)


def test_verdicts_say_what_happened_in_plain_words():
    acc = [_cand("accepted", "verified")] * 3
    assert slam_verdict(_result(41.4, 5.66, acc)) == \
        "loop closure lowered the ATE from 41.40 to 5.66 m with 3 loops (none wrong against the ground truth)."
    rej = [_cand("rejected", "too far apart: 50 m > 40 m")] * 40 + [_cand("rejected", "overlap 0.4 < 0.5")] * 9
    text = slam_verdict(_result(2.94, 2.94, rej))
    assert text.startswith("no loop accepted: 49 candidates rejected as too far apart (40), overlap (9)")
    assert "no loop candidate" in slam_verdict(_result(3.0, 3.0, []))
    assert "no GPS" in slam_verdict(_result(None, None, acc, wrong=None))


def test_undefined_metric_is_not_available_never_zero():
    from xpress_slam.evaluation.place_recognition import pr_metrics

    scores = np.array([0.9, 0.8, 0.7, 0.6])
    m, _ = pr_metrics(scores, np.array([True, True, False, True]), np.ones(4, bool))  # every query: a revisit
    assert math.isnan(m.roc_auc) and fmt(m.roc_auc) == "n/a"
    assert m.recall_at_1 == pytest.approx(0.75) and math.isfinite(m.pr_auc)
    m, _ = pr_metrics(scores, np.zeros(4, bool), np.zeros(4, bool))  # no query has a revisit
    assert math.isnan(m.recall_at_1) and math.isnan(m.pr_auc) and fmt(m.recall_at_1) == "n/a"


def test_batch_report_links_each_sequence(tmp_path):
    run = tmp_path / "seq_a" / "2020-01-01_00-00-00"
    run.mkdir(parents=True)
    (run / "report.html").write_text("<html></html>")
    batch = tmp_path / "batch" / "b1"
    batch.mkdir(parents=True)
    rows = [{"sequence": "seq_a", "status": "ok", "frames": 10, "ate_odometry_m": 2.0, "ate_loop_closed_m": 1.0,
             "ate_reduction_pct": 50.0, "run_dir": str(run)},
            {"sequence": "seq_b", "status": "failed", "error": "gt_pose.csv:2: not a number"}]
    html = write_batch_report(batch, rows).read_text()
    href = re.search(r'<a href="([^"]+)">seq_a</a>', html).group(1)
    assert not Path(href).is_absolute() and (batch / href).resolve() == (run / "report.html").resolve()
    assert "1 of 2 sequences ran" in html and "gt_pose.csv:2" in html


def test_gps_gap_keeps_kitti_files_aligned(small_sequence_dir, tmp_path):
    """A 20 s GPS outage: the frames in it drop out of every KITTI file and stay in the TUM estimates."""
    seq_dir = tmp_path / "gap"
    shutil.copytree(small_sequence_dir, seq_dir)
    gt = seq_dir / "gt_pose.csv"
    lines = gt.read_text().splitlines()
    head = [ln for ln in lines if not ln[:1].isdigit()]
    rows = [ln for ln in lines if ln[:1].isdigit()]
    t0 = int(rows[0].split(",")[0])
    keep = [ln for ln in rows if not (t0 + 40e9 <= int(ln.split(",")[0]) <= t0 + 60e9)]
    gt.write_text("\n".join(head + keep) + "\n")
    cfg = load_config(overrides={"backend": {"enabled": False}, "dataset": {"max_frames": 40}})
    result = SlamPipeline(cfg).run(open_sequence(seq_dir, cfg.dataset))
    run = write_slam_run(tmp_path / "out", result, cfg)
    counts = {p.name: _rows(p) for p in run.glob("*.kitti")}
    assert len(set(counts.values())) == 1 and counts["odometry.kitti"] <= 40 - 7
    assert _rows(run / "odometry.tum") == 40
    assert result.metrics_odometry.n_frames_without_gps >= 7


def test_frame_window_starts_at_jump(small_sequence):
    from xpress_slam.datasets.window import frame_window

    win = frame_window(small_sequence, 10)
    assert len(win) == len(small_sequence) - 10
    assert win[0].stamp_ns == small_sequence[10].stamp_ns == win.stamps_ns[0]
    assert frame_window(small_sequence, 0) is small_sequence


def test_version_option(capsys):
    from xpress_slam import __version__
    from xpress_slam.cli.app import main

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"xpress-slam {__version__}"


def test_odometry_run_folder_has_report_tracks_and_aligned_kitti(small_sequence_dir, tmp_path):
    from xpress_slam.cli.app import main

    out = tmp_path / "out"
    assert main(["odometry", str(small_sequence_dir), "--out", str(out), "--frames", "15", "--jump", "5"]) == 0
    run = (out / small_sequence_dir.name / "odometry" / "latest").resolve()
    for name in ("report.html", "tracks.geojson", "tracks.gpx", "ground_truth.tum"):
        assert (run / name).is_file(), name
    assert len({_rows(p) for p in run.glob("*.kitti")}) == 1
    assert _rows(run / "odometry.tum") == 15
    first = float((run / "odometry.tum").read_text().split()[0])
    stamps = open_sequence(small_sequence_dir).stamps_ns
    assert first == pytest.approx(stamps[5] * 1e-9, abs=1e-6)  # --jump 5 starts at frame 5
    assert "the odometry drifted" in (run / "report.html").read_text()


def test_run_without_gps_writes_report_and_map_in_the_odometry_frame(small_sequence, tmp_path):
    from xpress_slam.datasets.window import FrameWindow

    seq = FrameWindow(small_sequence, 0, 30)
    seq.gps = seq.ground_truth = None
    cfg = load_config(overrides=SMALL)
    result = SlamPipeline(cfg).run(seq)
    run = write_slam_run(tmp_path / "out", result, cfg)
    assert (run / "map.ply").is_file() and (run / "map.png").is_file()
    assert not (run / "map.tif").exists() and not (run / "tracks.geojson").exists()
    html = (run / "report.html").read_text()
    assert "<td>no GPS</td>" in html and slam_verdict(result) in html
    assert len({_rows(p) for p in run.glob("*.kitti")}) == 1


def test_one_cell_format_for_every_table():
    assert [fmt(v) for v in (None, float("nan"), float("inf"), 0.0, 1.234, 0.004, -0.004)] == \
        ["n/a", "n/a", "n/a", "0.00", "1.23", "0.004", "-0.004"]
    assert fmt(0.0004, 3) == "0.0004" and fmt(12.345, 1) == "12.3"
    assert [fmt(v) for v in (3, np.int64(7), True, np.bool_(False), np.float32(0.5), "ok")] == \
        ["3", "7", "yes", "no", "0.50", "ok"]
    assert fmt({"median": 2.5, "n": 4}) == "median=2.50, n=4" and fmt([1.0, None]) == "1.00, n/a" and fmt([]) == "-"
    assert [csv_cell(v) for v in (float("nan"), 1 / 3, np.float32(2.0), 5, None, True)] == \
        ["", "0.333333", "2", 5, None, True]


def test_write_table_writes_markdown_csv_and_json(tmp_path):
    rows = [{"name": "a|b", "ate_m": 1.234567, "ok": True}, {"name": "c", "ate_m": float("nan"), "extra": 2}]
    paths = write_table(tmp_path / "summary", rows)
    assert sorted(p.name for p in paths.values()) == ["summary.csv", "summary.json", "summary.md"]
    assert paths["md"].read_text().splitlines() == ["| name | ate_m | ok | extra |", "|---|---|---|---|",
                                                   "| a/b | 1.23 | yes |  |", "| c | n/a |  | 2 |"]
    assert paths["csv"].read_text().splitlines() == ["name,ate_m,ok,extra", "a|b,1.23457,True,", "c,,,2"]
    assert json.loads(paths["json"].read_text())["rows"][0] == {"name": "a|b", "ate_m": 1.234567, "ok": True}
    chosen = write_table(tmp_path / "results", rows, [("ate_m", "ATE (m)")], title="runs")["md"].read_text()
    assert chosen == "# runs\n\n| ATE (m) |\n|---|\n| 1.23 |\n| n/a |\n"


def test_one_track_drawing_for_every_trajectory_figure():
    from matplotlib.figure import Figure

    from xpress_slam.plotting.palette import LOOP_EDGE_COLOR, TRACK_COLORS
    from xpress_slam.plotting.trajectory import draw_tracks, loop_segments
    from xpress_slam.types import Trajectory

    t = np.arange(5.0)
    track = Trajectory(t, t * 10.0, t * 0.0, t * 0.0)
    segs = loop_segments(track, [(4, 0), (3, 1), (9, 0)])  # the last pair is off the track's end
    np.testing.assert_array_equal(segs, [[(40.0, 0.0), (0.0, 0.0)], [(30.0, 0.0), (10.0, 0.0)]])
    ax = Figure().add_subplot(1, 1, 1)
    draw_tracks(ax, {"odometry": track, "session b": track}, [track, None, track], segs)
    labels = [line.get_label() for line in ax.get_lines() if not line.get_label().startswith("_")]
    assert labels == ["GPS", "odometry", "session b", "loop edges (2)"]  # the references labelled once
    assert ax.get_lines()[0].get_color() == TRACK_COLORS["gps"] and ax.get_lines()[4].get_color() == "tab:orange"
    assert ax.collections[0].get_segments()[0].tolist() == [[40.0, 0.0], [0.0, 0.0]]
    assert ax.get_lines()[-1].get_color() == LOOP_EDGE_COLOR and ax.get_aspect() == 1.0


def test_uncertainty_ellipses_are_three_sigma_to_scale():
    from matplotlib.figure import Figure

    from xpress_slam.plotting.map import ELLIPSES_ALONG_TRACK, _ellipses

    ax = Figure().add_subplot(1, 1, 1)
    n = 4 * ELLIPSES_ALONG_TRACK
    centres = np.column_stack([np.arange(n) * 10.0, np.zeros(n)])
    rot = np.array([[np.cos(0.5), -np.sin(0.5)], [np.sin(0.5), np.cos(0.5)]])
    covs = np.tile(rot @ np.diag([16.0, 1.0]) @ rot.T, (n, 1, 1))  # sigma 4 m along 0.5 rad, 1 m across
    _ellipses(ax, centres, covs)
    assert len(ax.patches) == ELLIPSES_ALONG_TRACK
    e = ax.patches[1]
    assert e.center == (40.0, 0.0)
    assert e.width == pytest.approx(24.0) and e.height == pytest.approx(6.0)
    assert math.radians(e.angle) % math.pi == pytest.approx(0.5)
