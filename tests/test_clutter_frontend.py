"""The shared clutter front-end against known answers: land kept, rain and sea spikes removed, what lies
behind the clutter still found; the XPRESS window that follows the cluster count."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from xpress_slam.evaluation.clutter import clutter_truth, score_clutter_filter
from xpress_slam.place_recognition.config import XpressConfig
from xpress_slam.place_recognition.xpress import XpressDescriptor, XpressRecognizer
from xpress_slam.radar.clutter import ClutterFilter
from xpress_slam.radar.config import ClutterFilterConfig, PointsConfig
from xpress_slam.radar.points import extract_points
from xpress_slam.types import RadarFrame, RadarSettings

SIZE, RES = 1024, 3.25  # 1664 m to the image edge


def _scene(seed: int = 0):
    """A heading-up image: an island face at 800 m ahead, a rain shower round 1300 m to starboard with a
    vessel inside its far side at 1500 m, speckled; and the true masks of the echoes and the rain."""
    rng = np.random.default_rng(seed)
    c = (SIZE - 1) / 2.0
    i = np.arange(SIZE)
    fwd = (c - i)[:, None] * RES
    stbd = (i - c)[None, :] * RES
    r = np.hypot(fwd, stbd)
    bearing = np.degrees(np.arctan2(stbd, fwd)) % 360.0
    speckle = rng.gamma(3.0, 1.0 / 3.0, (SIZE, SIZE))
    db = np.full((SIZE, SIZE), -30.0)  # dB above the display threshold; 10.2 counts per dB
    island = (np.abs(((bearing + 180) % 360) - 180) < 12.0) & (r >= 800.0) & (r < 1100.0)
    rain_db = 9.0 - 0.5 * ((fwd - 0.0) ** 2 + (stbd - 1300.0) ** 2) / 350.0 ** 2 * 4.34
    vessel = (np.abs(bearing - 90.0) < 2.0) & (r >= 1500.0) & (r < 1560.0)
    power = 10 ** (db / 10) + 10 ** (rain_db / 10) * speckle
    power[island] += 10 ** (22.0 / 10) * speckle[island]
    power[vessel] += 10 ** (22.0 / 10) * speckle[vessel]
    image = np.clip(10.2 * 10.0 * np.log10(power), 0, 255).astype(np.uint8)
    image[r < 75.0] = 0
    echo = island | vessel
    rain = (10 ** (rain_db / 10) > 2.0 * 10 ** (22.0 / 10) * echo) & ~echo
    return image, echo, rain


def test_front_end_keeps_land_and_a_vessel_in_rain_and_removes_the_rain():
    image, echo, rain = _scene()
    keep = ClutterFilter().keep_mask(image, RES)
    s = score_clutter_filter(image, keep, echo, rain, threshold=1)
    assert s.echo_pixels > 5000 and s.clutter_pixels > 50000
    assert s.echo_recall >= 0.95
    assert s.clutter_removal >= 0.90
    # the filtered image still holds the island and the vessel, and the rain is gone
    out = ClutterFilter()(image, RES)
    assert (out[rain] > 0).mean() < 0.1 and (out[echo] > 0).mean() > 0.95


def test_first_return_extractor_finds_what_lies_behind_the_rain():
    image, echo, rain = _scene(1)
    settings = RadarSettings(resolution_m=RES, max_range_m=SIZE / 2 * RES, min_range_m=75.0, image_size_px=SIZE,
                             pulse_length_m=0.0)
    cfg = PointsConfig(clutter_k=0.0, threshold=60.0, k_per_azimuth=1)
    raw = extract_points(RadarFrame(0, image, settings), cfg)
    clean = extract_points(RadarFrame(0, ClutterFilter()(image, RES), settings), cfg)

    def starboard(pts):  # first returns towards the shower (bearing 85-95 deg)
        b = np.degrees(np.arctan2(-pts[:, 1], pts[:, 0])) % 360.0
        return np.hypot(*pts.T)[(b > 88.5) & (b < 91.5)]

    assert np.median(starboard(raw)) < 1400.0  # the bare threshold stops in the rain
    assert starboard(clean).size and np.all(np.abs(starboard(clean) - 1500.0) < 30.0)  # the vessel behind it


def test_front_end_wraps_a_sequence_once_and_only_when_enabled(small_sequence):
    from xpress_slam.datasets.filtered import ClutterFilteredSequence, with_clutter_filter

    on = with_clutter_filter(small_sequence, ClutterFilterConfig(enabled=True))
    assert isinstance(on, ClutterFilteredSequence) and with_clutter_filter(on, ClutterFilterConfig(enabled=True)) is on
    assert with_clutter_filter(small_sequence, ClutterFilterConfig()) is small_sequence  # off by default
    a, b = on[5].image, small_sequence[5].image
    assert np.all((a == b) | (a == 0)) and (a != b).any()  # the front-end only zeroes pixels
    assert len(on) == len(small_sequence) and on.name == small_sequence.name and on.settings == small_sequence.settings
    assert on.ground_truth is small_sequence.ground_truth


def test_truth_masks_of_the_simulator_split_rain_from_echoes():
    from xpress_slam.simulation import get_scenario, simulate
    from xpress_slam.simulation.weather import truth_masks

    cfg = get_scenario("small_loop", {"weather": {"rain": [{"center_m": (0.0, -300.0), "radius_m": 300.0,
                                                             "rain_rate_mmph": 30.0}]}})
    sim = simulate(cfg, seed=0, n_frames=2)
    image, echo, clutter = truth_masks(sim, 0)
    assert echo.any() and clutter.any() and not (echo & clutter).any()
    assert (image[clutter] > 60).sum() > 2000  # the shower shows
    np.testing.assert_array_equal(image, sim.render(0))  # truth rendering is the frame itself
    e, c = clutter_truth(np.array([10.0, 1.0, 1.0]), np.array([1.0, 10.0, 1.5]))
    assert e.tolist() == [True, False, False] and c.tolist() == [False, True, False]


def _descriptor(count: int) -> XpressDescriptor:
    h = np.zeros(100, np.float32)
    h[10:20] = 1.0
    return XpressDescriptor(h, count, np.zeros((count, 5)))


@pytest.mark.parametrize("relative, fallback, query_count, found", [
    (0.0, False, 80, False),  # the paper's p = 10: 60 clusters of a clear pass vs 80 in weather
    (0.5, False, 80, True),  # |60 - 80| <= 0.5 x 80
    (0.5, False, 15, False),  # max(10, 8) < 45
    (0.5, True, 15, True),  # nothing in the window: the whole database
])
def test_cluster_count_window_follows_the_count(relative, fallback, query_count, found):
    rec = XpressRecognizer(XpressConfig(cluster_count_relative=relative, cluster_count_fallback=fallback))
    rec.add(7, _descriptor(60))
    matches = rec.query(_descriptor(query_count))
    assert (len(matches) == 1 and matches[0].frame_id == 7) == found


def test_pr_eval_experiments_and_sweep_tasks_read_through_the_front_end(small_sequence_dir, monkeypatch):
    """``run_experiment`` (the plain pr-eval and every ``--sweep`` task) opens the window, then the front-end."""
    import xpress_slam.runs.pr_evaluation as pr_eval
    from xpress_slam.config import load_config

    seen = []

    class Seen(Exception):
        pass

    def spy(sequence, config):
        seen.append((sequence, config))
        raise Seen

    monkeypatch.setattr(pr_eval, "with_clutter_filter", spy)
    cfg = load_config(None, {"clutter_filter": {"enabled": True}})
    with pytest.raises(Seen):
        pr_eval.pr_task(small_sequence_dir, None, cfg, None, ["xpress"], None, 4, jump=2)
    sequence, config = seen[0]
    whole = pr_eval.open_window(small_sequence_dir, cfg.dataset, None, 0)
    assert config.enabled and sequence.stamps_ns[0] == whole.stamps_ns[2]  # the window, from --jump


# ---------------------------------------------------------------- scan-to-scan correlation

def _spike(image: np.ndarray, bearing_deg: float = 200.0, range_m: float = 1200.0):
    """``image`` with a sea spike: a compact bright patch (60 m x 1.5 deg) on quiet water, which the
    single-frame detector keeps (nothing in front to mistake it for)."""
    c = (SIZE - 1) / 2.0
    i = np.arange(SIZE)
    fwd, stbd = (c - i)[:, None] * RES, (i - c)[None, :] * RES
    r, b = np.hypot(fwd, stbd), np.degrees(np.arctan2(stbd, fwd)) % 360.0
    out = image.copy()
    out[(np.abs(b - bearing_deg) < 0.75) & (r >= range_m) & (r < range_m + 60.0)] = 230
    return out, (np.abs(b - bearing_deg) < 0.75) & (r >= range_m) & (r < range_m + 60.0)


class _Turns:
    """A sequence of given images and stamps (seconds)."""

    def __init__(self, images, stamps_s):
        self.images, self.stamps_s = images, stamps_s
        self.settings = RadarSettings(resolution_m=RES, max_range_m=SIZE / 2 * RES, image_size_px=SIZE)

    def __len__(self):
        return len(self.images)

    def __getitem__(self, i):
        return RadarFrame(int(self.stamps_s[i] * 1e9), self.images[i].copy(), self.settings, i)


def test_scan_correlation_keeps_what_persists_and_drops_a_one_turn_spike():
    from xpress_slam.datasets.filtered import ClutterFilteredSequence

    base, echo, _ = _scene(0)
    spiky, spike = _spike(_scene(1)[0])
    cfg = ClutterFilterConfig(enabled=True, scan_correlation=True)
    alone = ClutterFilter(cfg).detections(spiky, RES, 75.0)
    assert alone[spike].mean() > 0.9  # one turn cannot tell the spike from a buoy
    seq = ClutterFilteredSequence(_Turns([base, spiky, _scene(2)[0]], [0.0, 2.5, 5.0]), cfg)
    kept = seq.keep_mask(1)
    assert kept[spike].mean() < 0.05  # not there in the turns before and after: removed
    assert kept[echo & alone].mean() > 0.98  # the island and the vessel are there in every turn
    frame = seq[1]
    assert np.all(frame.image[spike] == 0) and np.all(frame.image[~kept] == 0)


@pytest.mark.parametrize("stamps_s, neighbours, spike_kept", [
    ([0.0, 2.5, 5.0], "either", False),
    ([0.0, 7.5, 15.0], "either", True),   # both neighbours more than 1.5 turns away: the single-frame result
    ([0.0, 7.5, 10.0], "either", False),  # a dropped turn before: the next turn alone decides
    ([0.0, 7.5, 10.0], "previous", True),  # ... but the causal mode has no neighbour left
])
def test_scan_correlation_without_a_neighbour_falls_back_to_the_single_frame(stamps_s, neighbours, spike_kept):
    from xpress_slam.datasets.filtered import ClutterFilteredSequence

    spiky, spike = _spike(_scene(1)[0])
    cfg = ClutterFilterConfig(enabled=True, scan_correlation=True, scan_neighbours=neighbours)
    kept = ClutterFilteredSequence(_Turns([_scene(0)[0], spiky, _scene(2)[0]], stamps_s), cfg).keep_mask(1)
    assert (kept[spike].mean() > 0.9) == spike_kept


def test_scan_correlation_off_is_the_single_frame_front_end():
    from xpress_slam.datasets.filtered import ClutterFilteredSequence

    spiky, _ = _spike(_scene(1)[0])
    for cfg in (ClutterFilterConfig(enabled=True, scan_correlation=False), ClutterFilterConfig(enabled=True)):
        seq = ClutterFilteredSequence(_Turns([_scene(0)[0], spiky, _scene(2)[0]], [0.0, 2.5, 5.0]), cfg)
        assert np.array_equal(seq[1].image, ClutterFilter(cfg)(spiky, RES, 75.0))  # off by default


def test_turn_alignment_finds_the_ego_motion_between_two_turns():
    from xpress_slam.radar.clutter import turn_alignment

    rng = np.random.default_rng(3)
    size = 256
    prev = np.zeros((size, size), np.float32)
    for _ in range(40):  # scattered islands of different sizes
        x, y = rng.integers(20, size - 20, 2)
        prev[y - rng.integers(1, 6): y + rng.integers(1, 6), x - rng.integers(1, 6): x + rng.integers(1, 6)] = 200.0
    c = (size - 1) / 2.0
    truth = np.vstack([cv2.getRotationMatrix2D((c, c), -3.0, 1.0), [0, 0, 1]])  # the ship yawed 3 deg to port
    truth[:2, 2] += (4.0, -2.5)  # and moved
    cur = cv2.warpAffine(prev, truth[:2], (size, size), flags=cv2.INTER_LINEAR)
    found = turn_alignment(prev, cur)
    corners = np.array([[30.0, 30.0, 1.0], [220.0, 40.0, 1.0], [128.0, 230.0, 1.0]]).T
    assert np.abs((found @ corners) - (truth @ corners))[:2].max() < 1.0  # px


def test_scan_correlate_tolerates_a_shift_within_its_tolerance():
    from xpress_slam.radar.clutter import scan_correlate

    det = np.zeros((100, 100), bool)
    det[40:50, 40:50] = True
    other = np.roll(det, 3, axis=1)
    assert scan_correlate(det, [(other, np.eye(3))], 4.0)[det].all()
    assert not scan_correlate(det, [(np.roll(det, 30, axis=1), np.eye(3))], 4.0).any()
    assert np.array_equal(scan_correlate(det, [], 4.0), det)  # no neighbour: as it was


def test_sea_clutter_round_the_ship_is_clutter_not_an_echo_starting_at_the_blind_zone():
    """Speckled sea clutter from the blind zone (75 m) out to 400 m, nothing else: the bins nearer than
    one training window have the clutter itself in front of them, not a dark (zero) level."""
    rng = np.random.default_rng(5)
    c = (SIZE - 1) / 2.0
    i = np.arange(SIZE)
    r = np.hypot((i - c)[:, None], (i - c)[None, :]) * RES
    sea_db = np.where(r < 400.0, 10.0 - 10.0 * r / 400.0, -30.0)
    power = 10 ** (-30.0 / 10) + 10 ** (sea_db / 10) * rng.gamma(1.0, 1.0, (SIZE, SIZE))
    image = np.clip(10.2 * 10.0 * np.log10(power), 0, 255).astype(np.uint8)
    image[r < 75.0] = 0
    det = ClutterFilter(ClutterFilterConfig(enabled=True)).detections(image, RES, 75.0)
    sea = (r >= 75.0) & (r < 400.0) & (image >= 90)
    assert sea.sum() > 1000 and det[sea].mean() < 0.1
