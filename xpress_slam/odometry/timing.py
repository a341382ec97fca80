"""The radar's timing found from its first turns: intra-scan motion, rotation sense, stamp moment. Pure code.

A recording rarely says how its images were made (MOANA and Pohang do not; some recorders deliver images
already compensated for the ship's motion). Three questions, seven cases (2 senses x 3 stamp moments, or
no intra-scan motion at all):

* **Intra-scan motion and rotation sense** change the shape of a turn. Between turns k and k+1 the
  echoes of the sector at bearing b shift in azimuth by the ship's yaw over one turn from the moment b is
  swept, ``Y(t_b + T) - Y(t_b)``. Over a turn, that moment runs through the turn clockwise, or
  counterclockwise, or (images from one pose) not at all; so when the ship's rate of turn changes (helm,
  waves) the sector shifts tilt across the bearings by the change of the whole-turn shift from turn k-1
  to k+1 times the sector's fraction of the turn minus 1/2. The gain of that tilt (``shear_gain``) is +1
  clockwise, -1 counterclockwise, 0 without intra-scan motion (noise pulls it towards 0). The sectors are
  registered by the circular correlation of their polar images (``radar.rotation``'s registration, sector
  by sector); the whole-turn shifts, by the same correlation of whole turns.
* **The stamp moment** (start / middle / end) changes no image: under a constant velocity another moment
  moves every point of a turn by one rigid motion, which a registration takes into the pose, and the turn
  is best deskewed to its middle whatever the stamp names. It changes the time each pose belongs to: a
  pose deskewed to the turn's middle is ``(0.5 - m) T`` later than its stamp, for a stamp at fraction
  ``m`` of a turn of ``T`` s. Against GPS that is a time offset, visible only where the ship's velocity
  changes (a rigid fit absorbs it on a straight line and on an arc of constant rate of turn):
  ``stamp_moment_from_gps`` finds the offset that best lays the poses on the GPS track, window by window.
  From radar alone the moment cannot be found (confidence 1/3 each).

Each item's confidence is a posterior probability under equal priors, in [1/k, 1] for k choices; a caller
keeps the value it assumed for an item found with less than ``MIN_CONFIDENCE``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Sequence as Seq

import cv2
import numpy as np
from scipy.special import ndtr

from ..evaluation.trajectory import gps_at_stamps
from ..geometry import fit_rigid_2d
from ..radar.config import PointsConfig
from ..radar.points import polar_image
from ..radar.rotation import rotation_from_spectra
from ..types import STAMP_MOMENTS, TIMING_FIELDS, GpsTrack, RadarFrame, RadarSettings

CALIBRATION_TURNS = 100
"""Turns read at the start of a run (fewer if the sequence is shorter)."""
WORK_SIZE_PX = 1024
"""Larger frames are area-averaged down to this size first (speed; a turn's shape stays a few pixels)."""
MIN_TURNS = 8
MIN_CONFIDENCE = 0.9
"""An item found with less confidence is not applied: the assumed value stays."""
MOTION_HYPOTHESES = ("none", "clockwise", "counterclockwise")
SECTORS = 24
"""Sectors of bearing (15 deg) whose shift from one turn to the next is measured."""
SECTOR_LAG_BINS = 16
"""Search of a sector's shift around the (median) whole turn's shift, in azimuth bins."""
SECTOR_MIN_ENERGY = 0.05
"""Sectors with less echo energy than this share of the strongest sector's are left out (open sea)."""
MAX_SHIFT_CHANGE_BINS = 10.0
"""Whole-turn shifts that change more than this from turn to turn (3.5 deg at 1024 bins) are not trusted."""
SENSE_GAIN_RANGE = (0.5, 1.5)
"""Gains a rotation sense gives (+ clockwise, - counterclockwise): 1 in theory; the noise of the pairs' yaw
shifts moves it by some tenths (0.9-1.3 on the island presets)."""
SE_INFLATION = 1.5
"""The gain's standard error is inflated by this much: neighbouring pairs share their images, and sector
shifts at the same bearing are correlated over a few turns. Over 6 sessions of twins_island the gain
scattered 1.1-1.4 times the least-squares error (``benchmarks/timing_calibration.py --seeds``)."""
OFFSET_WINDOW_TURNS = 20
"""Window of turns laid on the GPS track by one rigid fit (absorbs the odometry's slow drift)."""
OFFSET_STEP_TURNS = 0.05
OFFSET_SPAN_TURNS = 1.0
"""Time offsets tried against GPS: within +-this many turns of the stamps."""
GPS_MAX_GAP_S = 5.0


@dataclass(frozen=True)
class TimingCalibration:
    """What the first turns say about the radar's timing (see the module docstring)."""

    intra_scan_motion: bool
    rotation_direction: str
    """The better of the two senses (meaningful when ``intra_scan_motion``)."""
    stamp_moment: str
    """The moment the GPS time offset names; ``middle`` at confidence 1/3 without poses and GPS."""
    confidence: dict[str, float]
    """Per item of ``TIMING_FIELDS``."""
    scores: dict[str, float]
    """The shear gain measured, its standard error, the sector measurements used, each hypothesis's
    posterior (``p_none``, ...)."""
    moment_costs: dict[str, float] = field(default_factory=dict)
    """GPS fit cost (m^2, relative to the best offset) per stamp moment; empty without GPS."""
    time_offset_s: float | None = None
    """Poses (deskewed to the turn's middle) against GPS: their true time minus their stamp."""
    n_turns: int = 0

    def settled(self, item: str) -> bool:
        """Whether ``item`` was found with at least ``MIN_CONFIDENCE``."""
        if item != "intra_scan_motion" and not self.intra_scan_motion:
            return False
        return self.confidence.get(item, 0.0) >= MIN_CONFIDENCE

    def apply(self, settings: RadarSettings, items: Seq[str] = TIMING_FIELDS) -> RadarSettings:
        """``settings`` with each of ``items`` that was found confidently replaced by the found value."""
        changes = {k: getattr(self, k) for k in items if self.settled(k)}
        return replace(settings, **changes) if changes else settings

    def to_dict(self) -> dict[str, Any]:
        return {"intra_scan_motion": self.intra_scan_motion, "rotation_direction": self.rotation_direction,
                "stamp_moment": self.stamp_moment, "confidence": dict(self.confidence),
                "scores": dict(self.scores), "moment_costs_m2": dict(self.moment_costs),
                "time_offset_s": self.time_offset_s, "n_turns": self.n_turns}

    def describe(self) -> str:
        """One line for the log and the report."""
        c = self.confidence
        motion = (f"intra-scan motion, {self.rotation_direction} ({c['rotation_direction']:.2f})"
                  if self.intra_scan_motion else "no intra-scan motion")
        if self.time_offset_s is None:
            moment = "stamp moment not observable without poses and GPS"
        else:
            moment = (f"stamp at the {self.stamp_moment} of the turn ({c['stamp_moment']:.2f}, GPS offset "
                      f"{self.time_offset_s:+.2f} s)")
        return f"{motion} ({c['intra_scan_motion']:.2f}), {moment}, from {self.n_turns} turns"


# ---------------------------------------------------------------------------------------------- turns
def _work_frame(frame: RadarFrame) -> RadarFrame:
    """The frame area-averaged down to at most ``WORK_SIZE_PX`` (settings scaled to match)."""
    size = frame.image.shape[0]
    if size <= WORK_SIZE_PX:
        return frame
    k = int(np.ceil(size / WORK_SIZE_PX))
    small = cv2.resize(frame.image, (size // k, size // k), interpolation=cv2.INTER_AREA)
    s = frame.settings
    settings = replace(s, resolution_m=s.resolution_m * size / small.shape[0], image_size_px=small.shape[0])
    return replace(frame, image=small, settings=settings)


# ---------------------------------------------------------------------------------------------- stamp moment
def offset_costs(poses: np.ndarray, stamps_ns: np.ndarray, gps: GpsTrack, origin: tuple[float, float] | None,
                 offsets_s: np.ndarray) -> tuple[np.ndarray, int]:
    """Per time offset: the summed squared residual (m^2) of rigid fits of windows of the radar positions on
    the GPS track at ``stamps + offset``, and the number of positions fitted (windows with a GPS gap are left
    out at every offset)."""
    n = len(stamps_ns)
    w = min(OFFSET_WINDOW_TURNS, n)
    starts = range(0, max(n - w, 0) + 1, max(w // 2, 1))
    gps_xy = [gps_at_stamps(gps, origin, stamps_ns + int(round(o * 1e9)), GPS_MAX_GAP_S) for o in offsets_s]
    usable = np.logical_and.reduce([valid for _, valid in gps_xy])
    windows = [slice(s, s + w) for s in starts if usable[s:s + w].all()]
    costs = np.zeros(len(offsets_s))
    for i, (xy, _) in enumerate(gps_xy):
        for win in windows:
            r, t = fit_rigid_2d(poses[win, :2, 2], xy[win])
            costs[i] += float(np.sum((xy[win] - poses[win, :2, 2] @ r.T - t) ** 2))
    return costs, len(windows) * w


def stamp_moment_from_gps(poses: np.ndarray, stamps_ns: np.ndarray, period_s: float, gps: GpsTrack | None,
                          origin: tuple[float, float] | None) -> tuple[str, float, dict[str, float], float | None]:
    """(moment, confidence, cost per moment, time offset s) from poses deskewed to the middle of their turns;
    ``middle`` at confidence 1/3 without GPS over the turns."""
    moments = tuple(STAMP_MOMENTS)
    if gps is None or len(gps) < 2 or len(stamps_ns) < 6:
        return "middle", 1.0 / len(moments), {}, None
    grid = np.arange(-OFFSET_SPAN_TURNS, OFFSET_SPAN_TURNS + 1e-9, OFFSET_STEP_TURNS) * period_s
    candidates = np.array([(0.5 - STAMP_MOMENTS[m]) * period_s for m in moments])
    costs, n_fitted = offset_costs(poses, stamps_ns, gps, origin, np.concatenate([grid, candidates]))
    if n_fitted < 6:
        return "middle", 1.0 / len(moments), {}, None
    grid_costs, cand_costs = costs[:len(grid)], costs[len(grid):]
    best = int(np.argmin(grid_costs))
    # residual variance per coordinate at the best offset; windows of w positions fit 3 parameters each
    dof = max(2 * n_fitted - 3 * max(n_fitted // OFFSET_WINDOW_TURNS, 1), 1)
    sigma2 = max(grid_costs[best] / dof, 1e-6)
    # consecutive GPS errors are correlated (a slow walk): count the positions as a quarter as many
    log_lik = -(cand_costs - cand_costs.min()) / (2.0 * sigma2) / 4.0
    prob = np.exp(log_lik - log_lik.max())
    prob /= prob.sum()
    k = int(np.argmax(prob))
    rel = {m: float(c - grid_costs[best]) for m, c in zip(moments, cand_costs)}
    return moments[k], float(prob[k]), rel, float(grid[best])


# ---------------------------------------------------------------------------------------------- shape of a turn
@dataclass
class _TurnSignal:
    """What the shear measurement needs of one turn's polar image."""

    signal: np.ndarray
    """(n_azimuth, n_range - near) float32: the far three quarters of the range, each column mean-removed."""
    energy: np.ndarray
    """(SECTORS,) echo intensity above the point threshold per sector of bearing."""
    inverse_range: np.ndarray
    """(SECTORS,) echo-weighted mean of 1 / range (in range bins) per sector: how far a translation shifts
    the sector's echoes in bearing."""


def turn_signal(polar: np.ndarray, threshold: float) -> _TurnSignal:
    """The far three quarters of a polar image (near echoes move most in bearing with the ship's translation)."""
    near = polar.shape[1] // 4
    p = polar[:, near:].astype(np.float32)
    per = p.shape[0] // SECTORS
    echo = np.maximum(p[: per * SECTORS] - np.float32(threshold), 0.0).reshape(SECTORS, per, -1).sum(axis=1)
    energy = echo.sum(axis=1)
    inverse = (echo / (np.arange(near, polar.shape[1]) + 0.5)[None, :]).sum(axis=1) / np.maximum(energy, 1e-9)
    return _TurnSignal(p - p.mean(axis=0, keepdims=True), energy, inverse)


def sector_shifts(a: np.ndarray, b: np.ndarray, centre_bins: int) -> np.ndarray:
    """Azimuth shift (bins, sub-bin) of ``b``'s content against ``a``'s in each of ``SECTORS`` sectors of
    bearing, searched within ``SECTOR_LAG_BINS`` of ``centre_bins``."""
    n = a.shape[0]
    lags = np.arange(-SECTOR_LAG_BINS, SECTOR_LAG_BINS + 1) + centre_bins
    corr = np.stack([np.einsum("ij,ij->i", a, np.roll(b, -int(lag), axis=0)) for lag in lags], axis=1)
    per = n // SECTORS
    sec = corr[: per * SECTORS].reshape(SECTORS, per, len(lags)).sum(axis=1)
    k = np.clip(np.argmax(sec, axis=1), 1, len(lags) - 2)
    rows = np.arange(SECTORS)
    y0, y1, y2 = sec[rows, k - 1], sec[rows, k], sec[rows, k + 1]
    den = y0 - 2.0 * y1 + y2
    frac = np.where(np.abs(den) > 1e-9, 0.5 * (y0 - y2) / np.where(den == 0, 1.0, den), 0.0)
    return lags[k] + np.clip(frac, -0.5, 0.5)


def _pair_shifts(turns: list[_TurnSignal]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per consecutive pair of turns: the sector shifts (K, SECTORS), which sectors hold echoes, and the
    sectors' parallax regressor sin(bearing) / range."""
    n_az = turns[0].signal.shape[0]
    spectra = [np.fft.rfft(t.signal, axis=0) for t in turns]
    whole = np.array([rotation_from_spectra(spectra[k], spectra[k + 1], n_az).yaw_rad * n_az / (2 * np.pi)
                      for k in range(len(turns) - 1)])
    shifts = np.array([sector_shifts(turns[k].signal, turns[k + 1].signal,
                                     int(round(np.median(whole[max(k - 2, 0): k + 3]))))
                       for k in range(len(turns) - 1)])
    energy = np.array([t.energy for t in turns[:-1]])
    keep = (energy > 0) & (energy >= SECTOR_MIN_ENERGY * energy.max(axis=1, keepdims=True))
    bearing = (np.arange(SECTORS) + 0.5) * (2 * np.pi / SECTORS)
    parallax = np.sin(bearing)[None, :] * np.array([t.inverse_range for t in turns[:-1]])
    return shifts, keep, parallax


def _demeaned(values: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Each row minus its mean over the kept entries (NaN elsewhere, and in rows with fewer than two)."""
    out = np.full(values.shape, np.nan)
    for k in range(len(values)):
        m = keep[k] & np.isfinite(values[k])
        if m.sum() >= 2:
            out[k, m] = values[k, m] - values[k, m].mean()
    return out


def _yaw_per_pair(shifts: np.ndarray, keep: np.ndarray, parallax: np.ndarray) -> np.ndarray:
    """Each pair's yaw shift (bins) with the sectors' parallax from the ship's translation taken out (one
    translation per turn for the whole calibration, fitted within the pairs)."""
    px = _demeaned(parallax, keep)
    per_turn = 0.0
    for _ in range(3):
        adjusted = np.where(keep, shifts - per_turn * parallax, np.nan)
        residual = _demeaned(adjusted, keep)
        ok = np.isfinite(residual) & np.isfinite(px)
        if not ok.any():
            break
        per_turn += float(np.sum(residual[ok] * px[ok]) / max(np.sum(px[ok] ** 2), 1e-12))
    adjusted = np.where(keep, shifts - per_turn * parallax, np.nan)
    with np.errstate(all="ignore"):
        return np.array([np.nanmedian(row) if np.isfinite(row).any() else np.nan for row in adjusted]), \
            shifts - per_turn * parallax


def shear_gain(turns: list[_TurnSignal], settings: RadarSettings) -> tuple[float, float, int]:
    """How the yaw shift from one turn to the next varies over the bearings of a turn, against how it
    changes from turn to turn: the gain (1 clockwise, -1 counterclockwise, 0 without intra-scan motion),
    its standard error and the number of sector measurements used.

    Between turns k and k+1 the echoes of the sector at bearing b shift by the yaw over one turn from the
    moment b is swept, plus a parallax from the ship's translation (sin(b) / range, fitted once); across a
    turn that moment runs clockwise or counterclockwise, so within a pair the sector shifts follow the
    change of the pair's yaw shift from pair k-1 to k+1 times the sector's fraction of the turn, or do not
    vary at all. The gain is fitted within the pairs (each pair's mean taken out)."""
    shifts, keep, parallax = _pair_shifts(turns)
    yaw, corrected = _yaw_per_pair(shifts, keep, parallax)
    change = np.full(len(yaw), np.nan)
    change[1:-1] = 0.5 * (yaw[2:] - yaw[:-2])
    change[np.abs(change) > MAX_SHIFT_CHANGE_BINS] = np.nan  # a pair lost in clutter or open sea
    centres = (np.arange(SECTORS) + 0.5) * (2 * np.pi / SECTORS)
    fraction = replace(settings, rotation_direction="clockwise", stamp_moment="start").spoke_time_turns(centres)
    x = _demeaned(change[:, None] * (fraction - 0.5)[None, :], keep)
    y = _demeaned(corrected, keep)
    ok = np.isfinite(x) & np.isfinite(y)
    return _robust_gain(x[ok], y[ok])


def _robust_gain(x: np.ndarray, y: np.ndarray) -> tuple[float, float, int]:
    """Slope through the origin of y on x with Cauchy weights (a few rounds), and its standard error."""
    if len(x) < 10 or float(np.sum(x * x)) <= 0:
        return 0.0, float("inf"), len(x)
    w = np.ones(len(x))
    for _ in range(5):
        beta = float(np.sum(w * x * y) / np.sum(w * x * x))
        r = y - beta * x
        scale = 1.4826 * float(np.median(np.abs(r))) + 1e-6
        w = 1.0 / (1.0 + (r / (2.385 * scale)) ** 2)
    sigma2 = float(np.sum(w * r * r) / max(np.sum(w) - 1.0, 1.0))
    se = float(np.sqrt(sigma2 / np.sum(w * x * x))) * SE_INFLATION
    return beta, se, len(x)


def motion_probabilities(gain: float, se: float) -> dict[str, float]:
    """Posterior of ``MOTION_HYPOTHESES`` (equal priors) for a measured shear gain: 0 without intra-scan
    motion; for a sense, any gain in ``SENSE_GAIN_RANGE`` (or its negative) alike."""
    if not np.isfinite(se) or se <= 0:
        return {h: 1.0 / 3.0 for h in MOTION_HYPOTHESES}
    none = np.exp(-0.5 * (gain / se) ** 2) / (se * np.sqrt(2.0 * np.pi))
    lo, hi = SENSE_GAIN_RANGE  # the density averaged over the gains a sense gives
    cw = float(ndtr((hi - gain) / se) - ndtr((lo - gain) / se)) / (hi - lo)
    ccw = float(ndtr((hi + gain) / se) - ndtr((lo + gain) / se)) / (hi - lo)
    p = np.array([none, cw, ccw]) + 1e-300
    return dict(zip(MOTION_HYPOTHESES, (p / p.sum()).tolist()))


# ---------------------------------------------------------------------------------------------- the calibration
def calibrate_timing(frames: Seq[RadarFrame], points_config: PointsConfig | None = None, gps: GpsTrack | None = None,
                     origin: tuple[float, float] | None = None, poses: np.ndarray | None = None) -> TimingCalibration:
    """The radar's timing from a few dozen consecutive turns (``CALIBRATION_TURNS``).

    The stamp moment needs the frames' poses (``poses``, (N, 3, 3), deskewed to the middle of their turns,
    e.g. a finished odometry run) and the GPS track over them (``origin``: the local frame's (lat, lon),
    None = first fix); without both it stays ``middle`` at confidence 1/3."""
    points_config = points_config or PointsConfig()
    work = [_work_frame(f) for f in frames]
    if len(work) < MIN_TURNS:
        raise ValueError(f"timing calibration needs at least {MIN_TURNS} turns, got {len(work)}")
    settings = work[0].settings
    signals = [turn_signal(polar_image(f, points_config)[0], points_config.threshold) for f in work]
    gain, se, n_used = shear_gain(signals, settings)
    prob = motion_probabilities(gain, se)
    sense = max(("clockwise", "counterclockwise"), key=lambda h: prob[h])
    moving = prob["none"] < 0.5
    motion_conf = 1.0 - prob["none"] if moving else prob["none"]
    sense_conf = prob[sense] / max(1.0 - prob["none"], 1e-12)
    moment, moment_conf, costs, offset = "middle", 1.0 / len(STAMP_MOMENTS), {}, None
    if gps is not None and poses is not None and moving:
        stamps = np.array([f.stamp_ns for f in work], np.int64)
        moment, moment_conf, costs, offset = stamp_moment_from_gps(np.asarray(poses), stamps,
                                                                   settings.rotation_period_s, gps, origin)
    return TimingCalibration(bool(moving), sense, moment,
                             {"intra_scan_motion": motion_conf, "rotation_direction": sense_conf,
                              "stamp_moment": moment_conf},
                             {"shear_gain": gain, "shear_gain_se": se, "sector_measurements": n_used,
                              **{f"p_{h}": p for h, p in prob.items()}}, costs, offset, len(work))
