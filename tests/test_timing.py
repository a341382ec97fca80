"""The radar's timing found from the first turns (odometry/timing.py, odometry/timed.py): known answers on
small renders of every case, and how a run tells stated timing from assumed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from xpress_slam.config import XpressSlamConfig, load_config
from xpress_slam.datasets import open_sequence
from xpress_slam.geometry import se2
from xpress_slam.odometry.timed import TIMING_KEY, timing_config, with_found_timing
from xpress_slam.odometry.timing import (CALIBRATION_TURNS, MIN_CONFIDENCE, calibrate_timing, motion_probabilities,
                                         stamp_moment_from_gps)
from xpress_slam.simulation import get_scenario, simulate, simulate_to_folder
from xpress_slam.types import TIMING_FIELDS

SCENARIO = "small_loop"  # 512 px at 6.5 m/px, 8 m/s, tight turns
CASES = [{"intra_scan_motion": False}] + [{"rotation_direction": d, "stamp_moment": m}
                                          for d in ("clockwise", "counterclockwise") for m in ("start", "middle", "end")]


def _case_id(case: dict) -> str:
    return "none" if not case.get("intra_scan_motion", True) else f"{case['rotation_direction']}_{case['stamp_moment']}"


@pytest.fixture(scope="module", params=CASES, ids=_case_id)
def case_calibration(request):
    sim = simulate(get_scenario(SCENARIO, {"sensor": request.param}), seed=0, n_frames=CALIBRATION_TURNS)
    return request.param, calibrate_timing([sim[i] for i in range(len(sim))])


def test_each_case_is_found_and_never_confidently_wrong(case_calibration):
    case, cal = case_calibration
    moving = case.get("intra_scan_motion", True)
    assert cal.intra_scan_motion == moving
    if moving:
        assert cal.rotation_direction == case["rotation_direction"]
    for item in TIMING_FIELDS:  # an item a run would apply is right
        if cal.settled(item):
            assert getattr(cal, item) == ({"intra_scan_motion": moving, **case}[item])
    # from radar alone the stamp moment is unobservable: it is never decided
    assert cal.confidence["stamp_moment"] == pytest.approx(1.0 / 3.0)
    assert not cal.settled("stamp_moment")


def test_motion_probabilities_follow_the_gain():
    assert max(motion_probabilities(0.0, 0.05).items(), key=lambda kv: kv[1])[0] == "none"
    assert motion_probabilities(0.8, 0.1)["clockwise"] > 0.99
    assert motion_probabilities(-0.8, 0.1)["counterclockwise"] > 0.99
    flat = motion_probabilities(0.3, float("inf"))
    assert all(v == pytest.approx(1.0 / 3.0) for v in flat.values())


@pytest.mark.parametrize("moment", ["start", "middle", "end"])
def test_stamp_moment_from_gps_with_true_poses(moment):
    """Poses deskewed to the middle of the turn belong (0.5 - m) turns after the stamp; against a GPS track
    without a slow error that offset names the moment."""
    sim = simulate(get_scenario(SCENARIO, {"gps": {"walk_sigma_m": 0.0, "white_sigma_m": 0.5}}), seed=0,
                   n_frames=CALIBRATION_TURNS)
    period = sim.period_s
    t = (sim.stamps_ns - sim.stamps_ns[0]) * 1e-9 + (0.5 - {"start": 0.0, "middle": 0.5, "end": 1.0}[moment]) * period
    p = sim.motion.pose_at(np.maximum(t, 0.0))
    poses = se2(p[:, 0], p[:, 1], p[:, 2])
    found, conf, costs, offset = stamp_moment_from_gps(poses, sim.stamps_ns, period, sim.gps, sim.geodetic_origin)
    assert found == moment
    assert conf > 0.5
    assert set(costs) == {"start", "middle", "end"}
    assert offset == pytest.approx((0.5 - {"start": 0.0, "middle": 0.5, "end": 1.0}[moment]) * period, abs=0.3)


def _unstated_copy(tmp_path: Path, case: dict) -> Path:
    """A MOANA folder of the case whose radar_meta.yaml states no timing (as a real recording)."""
    root = simulate_to_folder(SCENARIO, tmp_path / "seq", seed=0, n_frames=30, overrides={"sensor": case})
    meta_path = root / "radar_meta.yaml"
    meta = yaml.safe_load(meta_path.read_text())
    for key in TIMING_FIELDS:
        meta["radar"].pop(key, None)
    meta.pop("simulator", None)
    meta_path.write_text(yaml.safe_dump(meta, sort_keys=False))
    return root


def test_stated_timing_is_used_as_stated(tmp_path):
    root = simulate_to_folder(SCENARIO, tmp_path / "seq", seed=0, n_frames=10,
                              overrides={"sensor": {"rotation_direction": "counterclockwise"}})
    timed = with_found_timing(open_sequence(root), XpressSlamConfig())
    record = timed.metadata[TIMING_KEY]
    assert record["source"] == {k: "files" for k in TIMING_FIELDS}
    assert record["calibration"] is None
    assert timed.settings.rotation_direction == "counterclockwise"


def test_unstated_timing_is_found_and_written_to_the_config(tmp_path):
    root = _unstated_copy(tmp_path, {"rotation_direction": "counterclockwise", "stamp_moment": "end"})
    seq = open_sequence(root)
    assert seq.settings.rotation_direction == "clockwise"  # the reader's assumption
    cfg = XpressSlamConfig()
    timed = with_found_timing(seq, cfg)
    record = timed.metadata[TIMING_KEY]
    assert record["calibration"] is not None
    assert record["source"]["stamp_moment"] == "assumed"
    assert record["calibration"]["rotation_direction"] == "counterclockwise"
    for item in ("intra_scan_motion", "rotation_direction"):
        if record["source"][item] == "found":
            assert record["calibration"]["confidence"][item] >= MIN_CONFIDENCE
            assert getattr(timed.settings, item) == record["calibration"][item]
            assert getattr(timing_config(cfg, timed).dataset, item) == record[item]
    assert timed[0].settings == timed.settings
    assert with_found_timing(timed, cfg) is timed  # never twice


def test_config_states_timing_or_turns_the_calibration_off(tmp_path):
    root = _unstated_copy(tmp_path, {"intra_scan_motion": False})
    stated = load_config(None, {"dataset": {"intra_scan_motion": False, "rotation_direction": "clockwise",
                                            "stamp_moment": "start"}})
    timed = with_found_timing(open_sequence(root), stated)
    assert timed.metadata[TIMING_KEY]["source"] == {k: "config" for k in TIMING_FIELDS}
    assert timed.settings.intra_scan_motion is False and timed.settings.stamp_moment == "start"
    assumed = with_found_timing(open_sequence(root), load_config(None, {"dataset": {"timing": "assumed"}}))
    assert assumed.metadata[TIMING_KEY]["calibration"] is None
    assert assumed.metadata[TIMING_KEY]["source"] == {k: "assumed" for k in TIMING_FIELDS}


def test_info_calibrate_prints_the_timing(tmp_path, capsys):
    from xpress_slam.cli.app import main

    root = _unstated_copy(tmp_path, {"rotation_direction": "clockwise", "stamp_moment": "middle"})
    assert main(["info", str(root), "--calibrate"]) == 0
    out = capsys.readouterr().out
    assert "timing: rotation direction" in out and "timing: calibration" in out and "shear gain" in out


def test_an_odometry_run_writes_the_timing_it_used(tmp_path):
    import json

    from xpress_slam.cli.app import main

    root = _unstated_copy(tmp_path, {"rotation_direction": "counterclockwise", "stamp_moment": "middle"})
    assert main(["odometry", str(root), "--out", str(tmp_path / "out")]) == 0
    run = tmp_path / "out" / root.name / "odometry" / "latest"
    timing = json.loads((run / "metrics.json").read_text())["timing"]
    assert set(timing["source"]) == set(TIMING_FIELDS)
    assert timing["source"]["stamp_moment"] == "assumed"
    written = load_config(run / "config.yaml").dataset
    for item in TIMING_FIELDS:  # the effective config states what was found, nothing else
        assert getattr(written, item) == (timing[item] if timing["source"][item] == "found" else None)
    assert "Radar timing" in (run / "report.html").read_text()
