"""The baselines' own invariances and yaw estimates, against known answers."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from xpress_slam.errors import ConfigError
from xpress_slam.place_recognition import METHODS, NotFittedError, make_place_recognizer
from xpress_slam.place_recognition.referee import REFEREE
from xpress_slam.place_recognition.scan_context import SCAN_CONTEXT
from xpress_slam.radar.polar import frame_polar
from xpress_slam.radar.rotation import estimate_rotation
from xpress_slam.types import RadarFrame, RadarSettings

SIZE = 512
SETTINGS = RadarSettings(resolution_m=3.25, max_range_m=SIZE / 2 * 3.25, min_range_m=30.0, image_size_px=SIZE)


def _scene(seed: int, n: int = 40) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = np.zeros((SIZE, SIZE), np.uint8)
    c = (SIZE - 1) / 2
    for _ in range(n):
        r, phi = rng.uniform(0.1, 0.45) * SIZE, rng.uniform(0, 2 * np.pi)
        x, y = int(c + r * np.cos(phi)), int(c + r * np.sin(phi))
        cv2.ellipse(img, (x, y), (int(rng.integers(3, 20)), int(rng.integers(2, 8))),
                    float(rng.uniform(0, 180)), 0, 360, int(rng.integers(150, 256)), -1)
    return img


def _ship_yawed(img: np.ndarray, yaw_deg: float) -> np.ndarray:
    """The heading-up image seen after the ship turns yaw_deg counter-clockwise (to port):
    the scene turns clockwise on screen."""
    c = (SIZE - 1) / 2.0
    m = cv2.getRotationMatrix2D((c, c), -yaw_deg, 1.0)
    return cv2.warpAffine(img, m, (SIZE, SIZE), flags=cv2.INTER_NEAREST)


def _frame(img: np.ndarray, i: int = 0) -> RadarFrame:
    return RadarFrame(i, img, SETTINGS, i)


def test_unknown_method_is_a_config_error():
    with pytest.raises(ConfigError, match="unknown place-recognition method"):
        make_place_recognizer("nope")


@pytest.mark.parametrize("yaw_deg", [30.0, -51.0, 120.0])
def test_scan_context_shift_gives_the_rotation_it_was_given(yaw_deg):
    pr = make_place_recognizer("scancontext")
    base = _scene(0)
    pr.add(0, pr.describe(_frame(base)))
    pr.add(1, pr.describe(_frame(_scene(1))))
    q = _ship_yawed(base, yaw_deg)
    m = pr.query(pr.describe(_frame(q)), k=1)[0]
    assert m.frame_id == 0
    sector_deg = 360.0 / SCAN_CONTEXT.n_sectors
    assert abs(np.degrees(m.yaw_rad) - yaw_deg) <= sector_deg
    # the same sign convention as the foundation's polar cross-correlation
    pa, _ = frame_polar(_frame(base), 720, mask_blind_zone=True)
    pb, _ = frame_polar(_frame(q), 720, mask_blind_zone=True)
    assert abs(np.degrees(estimate_rotation(pa, pb).yaw_rad - m.yaw_rad)) <= sector_deg


def test_ring_key_is_rotation_invariant():
    pr = make_place_recognizer("ringkey")
    a = pr.describe(_frame(_scene(0)))
    b = pr.describe(_frame(_ship_yawed(_scene(0), 73.0)))
    c = pr.describe(_frame(_scene(1)))
    d_same = np.linalg.norm(a.ring_key - b.ring_key)
    d_other = np.linalg.norm(a.ring_key - c.ring_key)
    assert d_same < 0.25 * d_other
    pr.add(0, a)
    pr.add(1, c)
    assert pr.query(b)[0].frame_id == 0


@pytest.mark.parametrize("yaw_deg", [40.0, -100.0])
def test_referee_free_space_is_rotation_invariant_and_a_referee_gives_the_yaw(yaw_deg):
    pr = make_place_recognizer("referee")
    a = pr.describe(_frame(_scene(0)))
    b = pr.describe(_frame(_ship_yawed(_scene(0), yaw_deg)))
    c = pr.describe(_frame(_scene(1)))
    assert np.linalg.norm(a.range_free - b.range_free) < 0.25 * np.linalg.norm(a.range_free - c.range_free)
    pr.add(0, a)
    pr.add(1, c)
    m = pr.query(b)[0]
    assert m.frame_id == 0
    sector_deg = 360.0 / REFEREE.n_sectors
    assert abs(np.degrees(m.yaw_rad) - yaw_deg) <= sector_deg


def _small_radvlad(method: str, **radvlad) -> tuple:
    from xpress_slam.place_recognition.radvlad import RadVladRecognizer, RadVladSettings

    settings = RadVladSettings(**{"n_clusters": 8, "n_range": 64, **radvlad})
    return RadVladRecognizer(settings, use_fft=method == "fft-radvlad"), settings


@pytest.mark.parametrize("method", ["radvlad", "fft-radvlad"])
def test_radvlad_with_a_reference_vocabulary_retrieves_the_same_place(method):
    pr, _ = _small_radvlad(method)
    frames = [_frame(_scene(s)) for s in range(4)]
    descs = [pr.describe(f) for f in frames]
    with pytest.raises(NotFittedError):
        pr.global_descriptor(descs[0])
    pr.fit(descs)
    for i, d in enumerate(descs):
        pr.add(i, d)
    v = pr.global_descriptor(descs[2])
    assert v.shape == (8 * 64,) and np.isclose(np.linalg.norm(v), 1.0, atol=1e-5)
    # a slightly different image of place 2 (weaker echoes, a few extra specks)
    img = (frames[2].image * 0.8).astype(np.uint8)
    img[np.random.default_rng(0).random(img.shape) < 0.0005] = 200
    m = pr.query(pr.describe(_frame(img)), k=1)[0]
    assert m.frame_id == 2


@pytest.mark.parametrize("method", ["radvlad", "fft-radvlad"])
def test_radvlad_without_a_reference_fits_its_vocabulary_on_the_growing_database(method):
    pr, cfg = _small_radvlad(method, fit_min_frames=3, refit_growth=2.0, refit_max_frames=6)
    descs = [pr.describe(_frame(_scene(s))) for s in range(7)]
    pr.add(0, descs[0])
    pr.add(1, descs[1])
    assert len(pr) == 2 and pr.query(descs[1]) == []  # no vocabulary yet: no match, no error
    pr.add(2, descs[2])  # 3 frames: fitted on them
    first = pr.centres.copy()
    assert pr.query(descs[1], k=1)[0].frame_id == 1
    for i in (3, 4, 5):  # the 6th frame (growth x 2) refits on all six; the last refit (12 > 6)
        pr.add(i, descs[i])
    assert not np.allclose(pr.centres, first)
    pr.add(6, descs[6])  # the vocabulary stays from now on
    # the same database as one fitted on those six frames up front, then filled
    ref = type(pr)(cfg, use_fft=pr.use_fft)
    ref.fit(descs[:6])
    for i, d in enumerate(descs):
        ref.add(i, d)
    np.testing.assert_allclose(pr.centres, ref.centres)
    for q in (1, 4, 6):
        assert [(m.frame_id, round(m.score, 5)) for m in pr.query(descs[q], k=3)] == \
            [(m.frame_id, round(m.score, 5)) for m in ref.query(descs[q], k=3)]
    assert len(pr) == len(ref) == 7


def test_fft_radvlad_rows_ignore_a_circular_shift_along_range():
    from xpress_slam.place_recognition.radvlad import local_rows

    polar = np.random.default_rng(0).random((16, 64)).astype(np.float32)
    a = local_rows(polar, 64, use_fft=True)
    b = local_rows(np.roll(polar, 9, axis=1), 64, use_fft=True)
    np.testing.assert_allclose(a, b, atol=1e-5)
    assert not np.allclose(local_rows(polar, 64, False), local_rows(np.roll(polar, 9, axis=1), 64, False))


@pytest.mark.parametrize("method", METHODS)
def test_every_method_follows_the_interface(method):
    pr = make_place_recognizer(method)
    frames = [_frame(_scene(s), s) for s in range(3)]
    descs = [pr.describe(f) for f in frames]
    if pr.needs_fit:
        from xpress_slam.place_recognition.radvlad import RadVladSettings

        pr = type(pr)(RadVladSettings(n_clusters=8), use_fft=pr.use_fft)
        descs = [pr.describe(f) for f in frames]
        pr.fit(descs)
    assert pr.query(descs[0]) == []
    for i, d in enumerate(descs):
        pr.add(10 + i, d)
    assert len(pr) == 3
    best = pr.query(descs[1], k=3)
    assert [m.frame_id for m in best][0] == 11
    assert all(best[i].score >= best[i + 1].score for i in range(len(best) - 1))
    assert [m.frame_id for m in pr.query(descs[1], k=3, max_id=10)] == [10]
    assert pr.query(descs[1], k=3, max_id=9) == []
    assert (best[0].yaw_rad is not None) == pr.gives_yaw
