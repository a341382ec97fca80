"""The place-recognition metrics on hand-computed examples, and the experiment end to end."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from xpress_slam.evaluation.place_recognition import (match_is_correct, pr_curves, pr_metrics,
                                                      revisit_ground_truth)
from xpress_slam.place_recognition import PlaceRecognitionConfig, make_place_recognizer
from xpress_slam.evaluation.config import PrEvaluationConfig
from xpress_slam.place_recognition.experiment import evaluate, run_inter_session, run_intra_session
from xpress_slam.types import RadarFrame, RadarSettings

# five queries: scores, top-1 correct, and whether a revisit existed (query 4 got no match)
SCORES = np.array([0.9, 0.8, 0.7, 0.6, np.nan])
CORRECT = np.array([True, False, True, False, False])
HAS_REVISIT = np.array([True, True, True, False, True])


def test_counts_per_threshold_by_hand():
    c = pr_curves(SCORES, CORRECT, HAS_REVISIT)
    np.testing.assert_array_equal(c.thresholds, [np.inf, 0.9, 0.8, 0.7, 0.6])
    np.testing.assert_array_equal(c.tp, [0, 1, 1, 2, 2])
    np.testing.assert_array_equal(c.fp, [0, 0, 1, 1, 2])
    np.testing.assert_array_equal(c.fn, [4, 3, 2, 1, 1])
    np.testing.assert_array_equal(c.tn, [1, 1, 1, 1, 0])
    np.testing.assert_allclose(c.precision, [1, 1, 0.5, 2 / 3, 0.5])
    np.testing.assert_allclose(c.recall, [0, 0.25, 1 / 3, 2 / 3, 2 / 3])
    np.testing.assert_allclose(c.fpr, [0, 0, 0.5, 0.5, 1.0])


def test_metrics_by_hand():
    m, _ = pr_metrics(SCORES, CORRECT, HAS_REVISIT)
    # PR trapezoids: 0.25*1 + (1/12)*0.75 + (1/3)*(0.5+2/3)/2 + 0
    assert m.pr_auc == pytest.approx(0.25 + 0.0625 + (1 / 3) * (7 / 12))
    # ROC trapezoids: 0 + 0.5*(0.25+1/3)/2 + 0 + 0.5*(2/3)
    assert m.roc_auc == pytest.approx(0.5 * (7 / 12) / 2 + 1 / 3)
    assert m.max_f1 == pytest.approx(2 / 3) and m.f1_threshold == pytest.approx(0.7)
    assert m.recall_at_1 == pytest.approx(0.5)
    assert (m.n_queries, m.n_with_revisit, m.n_correct_top1) == (5, 4, 2)


def test_ties_share_one_threshold_and_a_perfect_ranking_scores_one():
    c = pr_curves(np.array([0.5, 0.5, 0.2]), np.array([True, False, False]), np.array([True, True, False]))
    np.testing.assert_array_equal(c.tp, [0, 1, 1])
    np.testing.assert_array_equal(c.fp, [0, 1, 2])
    m, _ = pr_metrics(np.array([0.9, 0.8, 0.1, 0.05]), np.array([True, True, False, False]),
                      np.array([True, True, False, False]))
    assert m.pr_auc == pytest.approx(1.0) and m.roc_auc == pytest.approx(1.0) and m.max_f1 == pytest.approx(1.0)


def test_revisit_ground_truth_respects_radius_and_the_eligible_prefix():
    db = np.array([[0.0, 0.0], [50.0, 0.0], [200.0, 0.0], [np.nan, np.nan]])
    q = np.array([[10.0, 0.0], [140.0, 0.0], [180.0, 0.0], [1000.0, 0.0]])
    np.testing.assert_array_equal(revisit_ground_truth(q, db, None, 100.0), [True, True, True, False])
    np.testing.assert_array_equal(revisit_ground_truth(q, db, np.array([0, 0, 1, 3]), 100.0),
                                  [True, False, False, False])
    np.testing.assert_array_equal(match_is_correct(q[:2], db[[0, 3]], 100.0), [True, False])


class _LoopSequence:
    """An in-memory sequence: a ship circling an island of blobs twice, with known positions."""

    def __init__(self, n: int = 80, size: int = 256, seed: int = 0, name: str = "loop"):
        self.name = name
        self.settings = RadarSettings(resolution_m=10.0, max_range_m=size / 2 * 10.0, min_range_m=40.0,
                                      image_size_px=size)
        rng = np.random.default_rng(seed)
        self.world = rng.uniform(-900, 900, (70, 2))
        self.world = self.world[np.hypot(*self.world.T) > 150]
        self.sizes = rng.integers(1, 4, len(self.world))
        t = np.linspace(0, 4 * np.pi, n, endpoint=False)
        self.xy = np.stack([500 * np.cos(t), 500 * np.sin(t)], axis=1)
        self.yaw = t + np.pi / 2
        self.stamps_ns = np.arange(n, dtype=np.int64) * 2_500_000_000
        self.size = size

    def __len__(self) -> int:
        return len(self.xy)

    def __getitem__(self, i: int) -> RadarFrame:
        c, s = np.cos(self.yaw[i]), np.sin(self.yaw[i])
        rel = self.world - self.xy[i]
        fwd, port = rel @ np.array([c, s]), rel @ np.array([-s, c])
        img = np.zeros((self.size, self.size), np.uint8)
        cc = (self.size - 1) / 2
        for f, p, r in zip(fwd, port, self.sizes):
            cv2.circle(img, (int(round(cc - p / 10.0)), int(round(cc - f / 10.0))), int(r), 255, -1)
        return RadarFrame(int(self.stamps_ns[i]), img, self.settings, i)


def test_intra_session_experiment_finds_the_second_lap():
    seq = _LoopSequence()
    cfg = PlaceRecognitionConfig()
    protocol = PrEvaluationConfig(exclude_recent_frames=10)
    cfg.xpress.min_cluster_size_px = 4  # the drawn targets are small discs
    recs = {"xpress": make_place_recognizer("xpress", cfg), "scancontext": make_place_recognizer("scancontext", cfg)}
    exp = run_intra_session(seq, recs, seq.xy, protocol)
    run = exp.runs["xpress"]
    np.testing.assert_array_equal(run.query_index, np.arange(10, 80, 5))
    assert np.all(run.match_index <= run.query_index - 10)
    res = evaluate(exp, 100.0)
    m, _ = res["xpress"]
    # the second lap (frames >= 40) revisits the first; its queries must find it
    second = run.query_index >= 40
    assert m.n_with_revisit == int(second.sum())
    assert m.roc_auc > 0.9 and m.recall_at_1 > 0.8
    assert np.all(exp.cluster_counts >= 0)


def test_inter_session_experiment_and_radius_changes_only_the_ground_truth():
    db, q = _LoopSequence(n=40, name="db"), _LoopSequence(n=40, name="q")
    q.xy = q.xy + 20.0  # a slightly different track through the same world
    cfg = PlaceRecognitionConfig()
    cfg.xpress.min_cluster_size_px = 4  # the drawn targets are small discs
    recs = {"xpress": make_place_recognizer("xpress", cfg), "referee": make_place_recognizer("referee", cfg)}
    exp = run_inter_session(db, q, recs, db.xy, q.xy, PrEvaluationConfig())
    assert exp.runs["xpress"].max_db_index is None
    wide = evaluate(exp, 100.0)["xpress"][0]
    narrow = evaluate(exp, 10.0)["xpress"][0]
    assert wide.n_with_revisit == len(exp.runs["xpress"].query_index)
    assert narrow.n_with_revisit == 0
    assert wide.recall_at_1 > 0.8


def _write_moana(seq: _LoopSequence, root) -> None:
    from xpress_slam.datasets.moana import MoanaWriter
    from xpress_slam.geodesy import LocalFrame
    from xpress_slam.types import GpsTrack

    origin = (35.0, 129.0)
    lat, lon = LocalFrame(*origin).to_geodetic(seq.xy[:, 0], seq.xy[:, 1])
    w = MoanaWriter(root)
    for i in range(len(seq)):
        w.add_frame(int(seq.stamps_ns[i]), seq[i].image)
    w.finish(seq.settings, GpsTrack(seq.stamps_ns, lat, lon), geodetic_origin=origin)


@pytest.mark.slow
def test_cli_writes_the_tables_curves_and_figure(tmp_path, monkeypatch):
    import json

    from xpress_slam.cli.app import main
    from xpress_slam.place_recognition import radvlad

    monkeypatch.setattr(radvlad, "RADVLAD", radvlad.RadVladSettings(n_clusters=8, n_range=64))

    data = tmp_path / "loop"
    _write_moana(_LoopSequence(n=60), data)
    out = tmp_path / "out"
    code = main(["pr-eval", str(data), "--methods", "xpress,ringkey,fft-radvlad", "--out", str(out),
                 "--figure-frame", "30", "--sweep", "--config", str(_small_config(tmp_path))])
    assert code == 0
    run = out / "loop" / "pr-eval" / "latest"
    rows = json.loads((run / "results.json").read_text())["rows"]
    assert [r["method"] for r in rows] == ["XPRESS", "RingKey", "FFT-RadVLAD"]
    assert rows[0]["n_queries"] == len(range(10, 60, 5))
    md = (run / "results.md").read_text()
    assert "| XPRESS |" in md and "Recall@1" in md
    for name in ("pr_curve.png", "roc_curve.png", "xpress_frame_30.png", "sweep.md", "queries_xpress.csv",
                 "config.yaml", "curves.json", "sweep_grid.yaml"):
        assert (run / name).is_file(), name
    sweep = json.loads((run / "sweep.json").read_text())["rows"]
    assert {r["parameter"] for r in sweep} == {"revisit_radius_m", "descriptor_size", "cluster_count_tolerance"}
    assert main(["pr-eval", str(data), "--methods", "nope", "--out", str(out)]) == 1


def _small_config(tmp_path):
    path = tmp_path / "pr.yaml"
    path.write_text("evaluation:\n  place_recognition:\n    exclude_recent_frames: 10\n"
                    "place_recognition:\n  xpress:\n    min_cluster_size_px: 4\n")
    return path


def test_cli_inter_session_scores_against_the_other_sequence(tmp_path):
    import json

    from xpress_slam.cli.app import main

    _write_moana(_LoopSequence(n=40, name="db"), tmp_path / "db")
    q = _LoopSequence(n=40, name="q")
    q.xy = q.xy + 15.0
    _write_moana(q, tmp_path / "q")
    out = tmp_path / "out"
    assert main(["pr-eval", str(tmp_path / "q"), "--db", str(tmp_path / "db"), "--methods", "xpress,scancontext",
                 "--out", str(out), "--config", str(_small_config(tmp_path))]) == 0
    rows = json.loads((out / "q__vs__db" / "pr-eval" / "latest" / "results.json").read_text())["rows"]
    assert {r["kind"] for r in rows} == {"inter"}
    assert all(r["n_with_revisit"] == r["n_queries"] == 8 for r in rows)
    assert all(r["recall_at_1"] > 0.7 for r in rows)


def test_recent_window_uses_the_stricter_of_frames_and_seconds():
    from xpress_slam.place_recognition.experiment import recent_window_max_id

    stamps = np.arange(100, dtype=np.int64) * 2_500_000_000  # 2.5 s per frame
    assert recent_window_max_id(stamps, 60, 50, 0.0) == 10
    assert recent_window_max_id(stamps, 60, 10, 100.0) == 20  # 100 s = 40 frames
    assert recent_window_max_id(stamps, 60, 50, 10.0) == 10
    assert recent_window_max_id(stamps, 5, 50, 0.0) < 0


def test_sweep_grid_builds_one_xpress_per_extra_value_with_that_setting():
    from xpress_slam.place_recognition.experiment import PrSweepConfig
    from xpress_slam.place_recognition.experiment import sweep_recognizers

    cfg = PlaceRecognitionConfig()
    sweep = PrSweepConfig(clutter_k=[0.0], polar_histograms=["image"], binary_thresholds=[192])
    recs = sweep_recognizers(cfg, sweep, ["xpress"])
    assert recs["xpress[k=0.0]"].config.clutter_k == 0.0
    assert recs["xpress[hist=image]"].config.polar_histogram == "image"
    assert recs["xpress[thr=192]"].config.binary_threshold == 192
    assert recs["xpress[N=10]"].config.descriptor_size == 10
    # every variant differs from the default in its one field only
    assert recs["xpress[hist=image]"].config.clutter_k == cfg.xpress.clutter_k
    assert recs["xpress"].config == cfg.xpress


def test_the_ablation_grid_is_a_file_of_its_own_and_the_old_config_keys_say_so(tmp_path):
    """pr-eval --sweep-grid FILE: the lists it names replace the paper's, the rest stay; a bad value names
    the file and line; the SLAM config's old ``experiment.pr_sweep`` says where the grid went."""
    from xpress_slam.config import load_config
    from xpress_slam.errors import ConfigError
    from xpress_slam.place_recognition.experiment import PrSweepConfig
    from xpress_slam.runs.pr_evaluation import load_pr_sweep

    grid = tmp_path / "grid.yaml"
    grid.write_text("# extra rows\nbinary_thresholds: [64]\n")
    sweep = load_pr_sweep(grid)
    assert sweep.binary_thresholds == [64] and sweep.descriptor_sizes == PrSweepConfig().descriptor_sizes
    grid.write_text("binary_thresholds: [64]\npolar_histograms: [square]\n")
    with pytest.raises(ConfigError, match=r"grid.yaml:2: invalid ablation grid: polar_histograms"):
        load_pr_sweep(grid)
    old = tmp_path / "old.yaml"
    old.write_text("experiment:\n  pr_sweep:\n    clutter_k: [0]\n")
    with pytest.raises(ConfigError, match=r"old.yaml:3: experiment.pr_sweep.clutter_k was removed from the config: "
                                          r"it is now a file of its own, the pr-eval ablation grid: pr-eval "
                                          r"--sweep-grid FILE"):
        load_config(old)
