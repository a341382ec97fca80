"""Trajectory evaluation against GPS: association, SE(2) alignment, ATE and KITTI-style drift. Pure maths.

* **Reference**: GPS fixes projected to local metres (``geodesy.LocalFrame`` about ``origin``), linearly
  interpolated at the estimate's stamps; a stamp gets a position only when the fixes either side are
  at most ``MAX_GPS_GAP_S`` apart (frames without one are excluded and counted). ``origin`` is the
  sequence's ``geodetic_origin`` or, when it has none, the first GPS fix.
* **Alignment** (both always computed, each named): ``umeyama`` - the SE(2) least-squares fit of the
  estimated positions onto the reference, without scale (Umeyama 1991, as evo's ``align``);
  ``first`` - the first estimated position onto the first reference position, rotated so that the
  estimate's first ``FIRST_ALIGN_DISTANCE_M`` of travel points the way the reference's does (GPS
  has no heading to align a first pose with).
* **ATE**: translation error per frame after alignment; RMSE, mean, median, max.
* **Drift** (KITTI-style relative error): for every start frame i and every segment length L, j is
  the first frame L metres (of reference travel) further; translation error / L in %, yaw error / L
  in deg per 100 m, averaged over all segments. Against a reference with a true heading (the
  simulator's ground truth) this is the KITTI error ``inv(ref_i^-1 ref_j) (est_i^-1 est_j)``. GPS has
  no heading (and a ship's course differs from its heading by its drift angle), so against GPS the
  estimate's orientation in the reference frame at i is a local rotation fit of the two tracks
  over +-``SEGMENT_FIT_HALF_WINDOW_M`` of travel; the estimate's displacement i -> j, turned by it,
  is compared with the reference's, and the yaw error is the change of that rotation from i to j.
  GPS noise puts a floor under this: about sqrt(2) x the fix noise over L.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import logging

import numpy as np

from ..errors import XpressSlamError
from ..geometry import fit_rigid_2d, relative_pose, se2, se2_inverse, se2_params, wrap_angle
from ..types import GpsTrack, Trajectory
from .config import EvaluationConfig
from .gps_check import CheckedFixes, RejectedFix, check_fixes, first_position

ALIGNMENTS = ("umeyama", "first")

log = logging.getLogger(__name__)


MAX_GPS_GAP_S = 5.0
"""A radar stamp gets a GPS position only between fixes at most this far apart (other frames are excluded
from the metrics and counted): GPS logs at 1 Hz or faster, and the ship moves tens of metres in 5 s."""
SEGMENT_STEP_FRAMES = 1
"""A KITTI-style segment starts at every n-th frame (every frame: the most segments)."""
SEGMENT_FIT_HALF_WINDOW_M = 200.0
"""GPS has no heading: a segment start's orientation is fitted over +- this much travel."""
COURSE_WINDOW_M = 50.0
"""The GPS reference's yaw (TUM files) is its course over ground over this much travel."""
FIRST_ALIGN_DISTANCE_M = 50.0
"""'first' alignment turns the estimate's first displacement of this length onto the GPS's."""


class EvaluationError(XpressSlamError):
    """The trajectories cannot be evaluated (too little overlap, no GPS)."""


# ---------------------------------------------------------------------------------------------- reference
def default_origin(gps: GpsTrack, origin: tuple[float, float] | None) -> tuple[float, float]:
    """``origin`` when given, else the first GPS fix that is a position (not a 0, 0 no-fix row)."""
    if origin is not None:
        return float(origin[0]), float(origin[1])
    if gps is None or len(gps) == 0:
        raise EvaluationError("no GPS fixes to evaluate against")
    try:
        return first_position(gps)
    except ValueError as exc:
        raise EvaluationError(str(exc)) from None


def interpolate_positions(stamps_ns: np.ndarray, xy: np.ndarray, query_ns: np.ndarray,
                          max_gap_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of (M, 2) positions at query stamps; returns (N, 2) and a validity mask.

    A query is valid when it equals a sample stamp or lies between two samples at most
    ``max_gap_ns`` apart; queries outside the samples' span are invalid.
    """
    t = np.asarray(stamps_ns, np.int64)
    q = np.asarray(query_ns, np.int64)
    out = np.full((len(q), 2), np.nan)
    if len(t) == 0:
        return out, np.zeros(len(q), bool)
    hi = np.searchsorted(t, q, side="left")
    exact = (hi < len(t)) & (t[np.minimum(hi, len(t) - 1)] == q)
    lo = hi - 1
    inside = (lo >= 0) & (hi < len(t))
    lo_c, hi_c = np.clip(lo, 0, len(t) - 1), np.clip(hi, 0, len(t) - 1)
    gap = t[hi_c] - t[lo_c]
    valid = exact | (inside & (gap <= max_gap_ns))
    w = np.where(gap > 0, (q - t[lo_c]) / np.maximum(gap, 1), 0.0)
    interp = xy[lo_c] + w[:, None] * (xy[hi_c] - xy[lo_c])
    out[valid] = interp[valid]
    out[exact] = xy[hi_c[exact]]
    return out, valid


def course_over_ground(xy: np.ndarray, window_m: float) -> np.ndarray:
    """Direction of travel (ENU yaw) at each position, over ``window_m`` of path centred on it.

    Where the path is shorter than the window the overall direction is used; a ship at rest keeps
    the direction of the travel around it.
    """
    xy = np.asarray(xy, float)
    n = len(xy)
    if n < 2:
        return np.zeros(n)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    if s[-1] <= 1e-9:
        return np.zeros(n)
    keep = np.concatenate([[True], np.diff(s) > 1e-9])
    sk, xk, yk = s[keep], xy[keep, 0], xy[keep, 1]
    half = 0.5 * min(window_m, s[-1])
    a = np.clip(s - half, 0.0, s[-1])
    b = np.clip(s + half, 0.0, s[-1])
    # keep the window full length at the ends
    a = np.where(b - a < 2 * half, np.clip(b - 2 * half, 0.0, s[-1]), a)
    b = np.where(b - a < 2 * half, np.clip(a + 2 * half, 0.0, s[-1]), b)
    dx = np.interp(b, sk, xk) - np.interp(a, sk, xk)
    dy = np.interp(b, sk, yk) - np.interp(a, sk, yk)
    return np.arctan2(dy, dx)


def gps_at_stamps(gps: GpsTrack | None, origin: tuple[float, float] | None, stamps_ns: np.ndarray,
                  max_gap_s: float, checked: CheckedFixes | None = None) -> tuple[np.ndarray, np.ndarray]:
    """GPS at the radar stamps: (N, 2) local ENU metres about ``origin`` (lat, lon; None = the first fix),
    linearly interpolated between fixes at most ``max_gap_s`` apart, and the (N,) mask of the stamps that
    got a position (NaN rows where not). Only the fixes ``gps_check.check_fixes`` accepts are used
    (``checked``: its answer, when the caller has it already)."""
    stamps_ns = np.asarray(stamps_ns, np.int64)
    if gps is None or len(gps) == 0:
        return np.full((len(stamps_ns), 2), np.nan), np.zeros(len(stamps_ns), bool)
    checked = checked or checked_fixes(gps, origin)
    return interpolate_positions(checked.stamps_ns, checked.xy_m, stamps_ns, int(round(max_gap_s * 1e9)))


def checked_fixes(gps: GpsTrack, origin: tuple[float, float] | None) -> CheckedFixes:
    """``gps_check.check_fixes`` about ``default_origin``, what it rejected (or why it could not check) logged;
    EvaluationError when fewer than two fixes are left."""
    checked = check_fixes(gps, default_origin(gps, origin))
    for message in ([checked.summary()] if checked.rejected else []) + [checked.warning] * bool(checked.warning):
        log.warning("%s", message)
    if len(checked.stamps_ns) < 2:
        raise EvaluationError(f"only {len(checked.stamps_ns)} of {len(gps)} GPS fixes are plausible: "
                              + checked.summary())
    return checked


def gps_reference(gps: GpsTrack, origin: tuple[float, float] | None, stamps_ns: np.ndarray,
                  cfg: EvaluationConfig | None = None) -> Trajectory:
    """GPS in local ENU metres at the radar stamps that have a fix within the gap limit.

    Returns only the stamps with a position (``np.isin(stamps_ns, ref.stamps_ns)`` tells which); the
    yaw is the course over ground (GPS has no heading). ``origin``: (lat, lon), or None for the first fix.
    """
    return gps_reference_checked(gps, origin, stamps_ns, cfg)[0]


def gps_reference_checked(gps: GpsTrack, origin: tuple[float, float] | None, stamps_ns: np.ndarray,
                          cfg: EvaluationConfig | None = None) -> tuple[Trajectory, CheckedFixes]:
    """``gps_reference`` and the fixes it was built from, with those rejected (``gps_check``; logged here)."""
    cfg = cfg or EvaluationConfig()
    if gps is None or len(gps) < 2:
        raise EvaluationError("need at least two GPS fixes to build a reference")
    checked = checked_fixes(gps, origin)
    pos, valid = gps_at_stamps(gps, origin, stamps_ns, MAX_GPS_GAP_S, checked)
    stamps = np.asarray(stamps_ns, np.int64)[valid]
    xy = pos[valid]
    yaw = course_over_ground(xy, COURSE_WINDOW_M)
    return Trajectory(stamps, xy[:, 0], xy[:, 1], yaw, frame="enu"), checked


def position_errors(est: Trajectory, ref: Trajectory) -> np.ndarray:
    """Per pose of ``est``: its distance to the reference position at the same stamp (NaN where the
    reference has none); no alignment (both in one frame)."""
    err = np.full(len(est), np.nan)
    _, ie, ir = np.intersect1d(est.stamps_ns, ref.stamps_ns, return_indices=True)
    err[ie] = np.hypot(*(est.xy[ie] - ref.xy[ir]).T)
    return err


# ---------------------------------------------------------------------------------------------- alignment
def umeyama_se2(source_xy: np.ndarray, target_xy: np.ndarray) -> np.ndarray:
    """3x3 SE(2) minimising sum |T source - target|^2 (no scale; Umeyama 1991)."""
    if len(source_xy) < 2:
        raise EvaluationError(f"alignment needs at least 2 poses, got {len(source_xy)}")
    r, t = fit_rigid_2d(source_xy, target_xy)
    m = np.eye(3)
    m[:2, :2], m[:2, 2] = r, t
    return m


def first_pose_se2(source_xy: np.ndarray, target_xy: np.ndarray, target_dist_m: np.ndarray,
                   distance_m: float) -> np.ndarray:
    """3x3 SE(2) putting the first source position on the first target position, with the rotation
    that turns the source's displacement to the first frame ``distance_m`` along the target onto the
    target's (the whole track when shorter)."""
    p, q = np.asarray(source_xy, float), np.asarray(target_xy, float)
    if len(p) < 2:
        raise EvaluationError(f"alignment needs at least 2 poses, got {len(p)}")
    k = int(np.searchsorted(target_dist_m, distance_m, side="left"))
    k = min(max(k, 1), len(p) - 1)
    dp, dq = p[k] - p[0], q[k] - q[0]
    angle = np.arctan2(dq[1], dq[0]) - np.arctan2(dp[1], dp[0]) if np.hypot(*dp) > 1e-9 else 0.0
    m = se2(0.0, 0.0, angle)
    m[:2, 2] = q[0] - m[:2, :2] @ p[0]
    return m


def align(est: Trajectory, ref: Trajectory, method: str, cfg: EvaluationConfig | None = None) -> np.ndarray:
    """The SE(2) that maps ``est`` (same stamps as ``ref``) onto ``ref`` by the named method."""
    cfg = cfg or EvaluationConfig()
    if method == "umeyama":
        return umeyama_se2(est.xy, ref.xy)
    if method == "first":
        return first_pose_se2(est.xy, ref.xy, ref.path_length_m(), FIRST_ALIGN_DISTANCE_M)
    raise ValueError(f"unknown alignment {method!r} (known: {', '.join(ALIGNMENTS)})")


# ---------------------------------------------------------------------------------------------- metrics
def ate_stats(errors_m: np.ndarray) -> dict[str, float]:
    e = np.asarray(errors_m, float)
    return {"rmse_m": float(np.sqrt(np.mean(e ** 2))), "mean_m": float(np.mean(e)),
            "median_m": float(np.median(e)), "max_m": float(np.max(e))}


@dataclass
class SegmentErrors:
    """KITTI-style relative errors of one segment length."""

    length_m: float
    n_segments: int
    drift_pct: float
    drift_deg_per_100m: float

    def to_dict(self) -> dict[str, float | int]:
        return {"length_m": self.length_m, "n_segments": self.n_segments, "drift_pct": _num(self.drift_pct),
                "drift_deg_per_100m": _num(self.drift_deg_per_100m)}


def local_rotation_offsets(est_xy: np.ndarray, ref_xy: np.ndarray, dist_m: np.ndarray,
                           half_window_m: float) -> np.ndarray:
    """Per frame i: the rotation (rad) that best turns the estimate onto the reference over the frames
    within ``half_window_m`` of travel of i (a local 2-D Umeyama fit; the estimate's orientation in the
    reference's frame when the reference has no heading)."""
    p, q = np.asarray(est_xy, float), np.asarray(ref_xy, float)
    n = len(p)
    p0, q0 = p - p.mean(axis=0), q - q.mean(axis=0)  # better conditioned sums
    cols = np.stack([np.ones(n), p0[:, 0], p0[:, 1], q0[:, 0], q0[:, 1], p0[:, 0] * q0[:, 0],
                     p0[:, 1] * q0[:, 1], p0[:, 0] * q0[:, 1], p0[:, 1] * q0[:, 0]], axis=1)
    cs = np.vstack([np.zeros((1, cols.shape[1])), np.cumsum(cols, axis=0)])
    lo = np.searchsorted(dist_m, dist_m - half_window_m, side="left")
    hi = np.searchsorted(dist_m, dist_m + half_window_m, side="right")
    sums = cs[hi] - cs[lo]
    cnt = sums[:, 0]
    mpx, mpy, mqx, mqy = (sums[:, k] / cnt for k in (1, 2, 3, 4))
    sxx = sums[:, 5] - cnt * mpx * mqx
    syy = sums[:, 6] - cnt * mpy * mqy
    sxy = sums[:, 7] - cnt * mpx * mqy  # sum p_x q_y
    syx = sums[:, 8] - cnt * mpy * mqx  # sum p_y q_x
    return np.arctan2(sxy - syx, sxx + syy)


def segment_errors(est: Trajectory, ref: Trajectory, lengths_m: list[float], step_frames: int = 1,
                   orientation: str = "local_fit", half_window_m: float = 200.0) -> list[SegmentErrors]:
    """Relative errors over travelled-distance segments (KITTI devkit style, lengths from ``ref``).

    ``orientation='yaw'``: the KITTI error ``inv(ref_i^-1 ref_j) (est_i^-1 est_j)`` with both
    trajectories' own yaw (a reference with true heading). ``'local_fit'`` (GPS, no heading): the
    estimate's displacement i -> j is turned by its local rotation offset to the reference at i
    (``local_rotation_offsets``) and compared with the reference's; the yaw error is the change of
    that offset from i to j.
    """
    dist = ref.path_length_m()
    starts = np.arange(0, len(ref), step_frames)
    if orientation == "yaw":
        e_m, r_m = est.se2(), ref.se2()
    elif orientation == "local_fit":
        theta = local_rotation_offsets(est.xy, ref.xy, dist, half_window_m)
    else:
        raise ValueError(f"unknown segment orientation {orientation!r}")
    out = []
    for length in lengths_m:
        ends = np.searchsorted(dist, dist[starts] + length, side="left")
        ok = ends < len(ref)
        i, j = starts[ok], ends[ok]
        if len(i) == 0:
            out.append(SegmentErrors(float(length), 0, float("nan"), float("nan")))
            continue
        if orientation == "yaw":
            p = se2_params(relative_pose(relative_pose(r_m[i], r_m[j]), relative_pose(e_m[i], e_m[j])))
            t_err = np.hypot(p[:, 0], p[:, 1])
            r_err = np.abs(wrap_angle(p[:, 2]))
        else:
            c, s = np.cos(theta[i]), np.sin(theta[i])
            de = est.xy[j] - est.xy[i]
            de_in_ref = np.stack([c * de[:, 0] - s * de[:, 1], s * de[:, 0] + c * de[:, 1]], axis=1)
            t_err = np.hypot(*(de_in_ref - (ref.xy[j] - ref.xy[i])).T)
            r_err = np.abs(wrap_angle(theta[j] - theta[i]))
        out.append(SegmentErrors(float(length), int(len(i)), float(np.mean(t_err / length) * 100.0),
                                 float(np.rad2deg(np.mean(r_err / length)) * 100.0)))
    return out


def _num(v: float) -> float | None:
    return None if v is None or not np.isfinite(v) else float(v)


@dataclass
class TrajectoryMetrics:
    """Everything the evaluation of one estimate gives; ``to_dict()`` is JSON-ready."""

    alignment: str
    """Name of the alignment of the headline ATE numbers and of ``aligned``."""
    ate_rmse_m: float
    ate_mean_m: float
    ate_median_m: float
    ate_max_m: float
    ate_by_alignment: dict[str, dict[str, float]]
    """ATE stats under every alignment, by name ('umeyama', 'first')."""
    alignment_se2: dict[str, np.ndarray]
    """The 3x3 estimate -> reference transform of every alignment."""
    drift_pct: float
    """Mean translational drift over all segments of all lengths (%)."""
    drift_deg_per_100m: float
    segments: list[SegmentErrors]
    n_frames: int
    """Frames of the estimate."""
    n_frames_used: int
    n_frames_without_gps: int
    path_length_m: float
    """Distance travelled along the reference over the frames used."""
    aligned: Trajectory
    """The estimate over the frames used, aligned to the reference (headline alignment)."""
    reference: Trajectory
    errors_m: np.ndarray
    """Per used frame: position error after the headline alignment."""
    distance_m: np.ndarray
    """Per used frame: reference distance travelled since the first used frame."""
    errors_by_alignment: dict[str, np.ndarray] = field(default_factory=dict)
    gps_rejected: list[RejectedFix] = field(default_factory=list)
    """The GPS fixes left out of the reference as implausible (``gps_check``); empty against ground truth."""

    def reference_in_estimate_frame(self) -> Trajectory:
        """The reference carried into the estimate's own frame (inverse of the Umeyama alignment)."""
        return self.reference.transformed(se2_inverse(self.alignment_se2["umeyama"]))

    def to_dict(self) -> dict[str, Any]:
        return {
            "alignment": self.alignment,
            "ate_rmse_m": self.ate_rmse_m, "ate_mean_m": self.ate_mean_m, "ate_median_m": self.ate_median_m,
            "ate_max_m": self.ate_max_m,
            "ate_by_alignment": {k: dict(v) for k, v in self.ate_by_alignment.items()},
            "alignment_se2": {k: v.tolist() for k, v in self.alignment_se2.items()},
            "drift_pct": _num(self.drift_pct), "drift_deg_per_100m": _num(self.drift_deg_per_100m),
            "segments": [s.to_dict() for s in self.segments],
            "n_frames": self.n_frames, "n_frames_used": self.n_frames_used,
            "n_frames_without_gps": self.n_frames_without_gps, "path_length_m": self.path_length_m,
            "n_gps_fixes_rejected": len(self.gps_rejected),
            "gps_fixes_rejected": [r.to_dict() for r in self.gps_rejected],
        }


def evaluate_against_reference(est: Trajectory, ref: Trajectory, cfg: EvaluationConfig | None = None,
                               n_frames: int | None = None, reference_has_heading: bool = False
                               ) -> TrajectoryMetrics:
    """Metrics of ``est`` against a reference trajectory; poses are matched by identical stamps.

    ``reference_has_heading``: the reference's yaw is a true heading (simulator ground truth), so
    the drift is the plain KITTI error; otherwise (GPS) the segments use local rotation fits.
    """
    cfg = cfg or EvaluationConfig()
    common, ie, ir = np.intersect1d(est.stamps_ns, ref.stamps_ns, return_indices=True)
    if len(common) < 2:
        raise EvaluationError(f"only {len(common)} of {len(est)} estimated poses have a reference pose; "
                              "need at least 2")
    e, r = est.subset(ie), ref.subset(ir)
    transforms, errors, stats = {}, {}, {}
    for name in ALIGNMENTS:
        m = align(e, r, name, cfg)
        moved = e.transformed(m)
        err = np.hypot(moved.x - r.x, moved.y - r.y)
        transforms[name], errors[name], stats[name] = m, err, ate_stats(err)
    head = cfg.alignment
    segs = segment_errors(e, r, list(cfg.segment_lengths_m), SEGMENT_STEP_FRAMES,
                          "yaw" if reference_has_heading else "local_fit", SEGMENT_FIT_HALF_WINDOW_M)
    valid = [s for s in segs if s.n_segments > 0]
    w = np.array([s.n_segments for s in valid], float)
    drift = float(np.average([s.drift_pct for s in valid], weights=w)) if valid else float("nan")
    drift_deg = float(np.average([s.drift_deg_per_100m for s in valid], weights=w)) if valid else float("nan")
    dist = r.path_length_m()
    aligned = e.transformed(transforms[head])
    aligned.frame = r.frame
    n_total = len(est) if n_frames is None else int(n_frames)
    s = stats[head]
    return TrajectoryMetrics(head, s["rmse_m"], s["mean_m"], s["median_m"], s["max_m"], stats, transforms,
                             drift, drift_deg, segs, n_total, len(common), n_total - len(common),
                             float(dist[-1]), aligned, r, errors[head], dist, errors)


def evaluate_trajectory(est: Trajectory, gps: GpsTrack, origin: tuple[float, float] | None,
                        cfg: EvaluationConfig | None = None) -> TrajectoryMetrics:
    """Metrics of an estimated trajectory against GPS (``origin``: (lat, lon), None = first fix)."""
    cfg = cfg or EvaluationConfig()
    return _against_gps(est, *gps_reference_checked(gps, origin, est.stamps_ns, cfg), cfg)


def _against_gps(est: Trajectory, ref: Trajectory, checked: CheckedFixes, cfg: EvaluationConfig) -> TrajectoryMetrics:
    """Metrics of ``est`` against the GPS reference at its stamps (``gps_reference``)."""
    if len(ref) < 2:
        raise EvaluationError(f"only {len(ref)} of {len(est)} frames have a GPS fix within "
                              f"{MAX_GPS_GAP_S} s; nothing to evaluate")
    m = evaluate_against_reference(est, ref, cfg, n_frames=len(est), reference_has_heading=False)
    m.gps_rejected = list(checked.rejected)
    return m


def evaluate_against_ground_truth(est: Trajectory, truth: Trajectory,
                                  cfg: EvaluationConfig | None = None) -> TrajectoryMetrics:
    """Metrics against true poses with heading (the simulator's), interpolated at the estimate's stamps
    inside the truth's span; the drift is the plain KITTI error."""
    cfg = cfg or EvaluationConfig()
    t = np.asarray(est.stamps_ns, np.int64)
    inside = (t >= truth.stamps_ns[0]) & (t <= truth.stamps_ns[-1]) if len(truth) else np.zeros(len(t), bool)
    ref = truth.interpolate(t[inside])
    ref.frame = truth.frame
    return evaluate_against_reference(est, ref, cfg, n_frames=len(est), reference_has_heading=True)


@dataclass
class RunEvaluation:
    """The trajectories of one run (by name, all at the same stamps) against GPS and ground truth."""

    geodetic_origin: tuple[float, float] | None = None
    """(lat, lon) of the local ENU frame of the GPS reference and metrics (None without GPS)."""
    gps_reference: Trajectory | None = None
    """GPS at the radar stamps (local ENU; ``gps_reference``), when the run has GPS."""
    gps: dict[str, TrajectoryMetrics] = field(default_factory=dict)
    """Per trajectory: its metrics against GPS (all of them, or none when the evaluation failed)."""
    truth: dict[str, TrajectoryMetrics] = field(default_factory=dict)
    """Per trajectory: its metrics against the true poses (when asked for and possible)."""
    gps_error: str | None = None
    """Why the GPS evaluation failed (None: it did not, or there was no GPS)."""
    truth_error: str | None = None
    notes: list[str] = field(default_factory=list)
    """One line per evaluation not done, and why."""


def gps_notes(metrics: TrajectoryMetrics, checked: CheckedFixes) -> list[str]:
    """What a reader of the metrics must know about the GPS they were measured against: fixes rejected,
    frames without GPS."""
    notes = ([checked.summary()] if checked.rejected else []) + ([checked.warning] if checked.warning else [])
    if metrics.n_frames_without_gps:
        notes.append(f"the GPS covers {metrics.n_frames_used} of {metrics.n_frames} frames: the metrics are over "
                     f"those {metrics.n_frames_used} only")
    return notes


def evaluate_run(trajectories: dict[str, Trajectory], gps: GpsTrack | None, origin: tuple[float, float] | None,
                 truth: Trajectory | None = None, cfg: EvaluationConfig | None = None) -> RunEvaluation:
    """Every trajectory of a run against the GPS (at least two fixes; one reference at the radar stamps
    for all) and, when ``truth`` is given, against the true poses. A failed evaluation is a note."""
    cfg = cfg or EvaluationConfig()
    out = RunEvaluation()
    if gps is None or len(gps) < 2:
        out.notes.append("no GPS: trajectories not evaluated")
    else:
        try:
            out.geodetic_origin = default_origin(gps, origin)
            out.gps_reference, checked = gps_reference_checked(gps, origin,
                                                               next(iter(trajectories.values())).stamps_ns, cfg)
            out.gps = {name: _against_gps(est, out.gps_reference, checked, cfg) for name, est in trajectories.items()}
            out.notes += gps_notes(next(iter(out.gps.values())), checked)
        except XpressSlamError as exc:
            out.gps_error = f"evaluation against GPS failed: {exc}"
            out.notes.append(out.gps_error)
    if truth is not None and len(truth) >= 2:
        try:
            out.truth = {name: evaluate_against_ground_truth(est, truth, cfg) for name, est in trajectories.items()}
        except XpressSlamError as exc:
            out.truth_error = f"evaluation against ground truth failed: {exc}"
            out.notes.append(out.truth_error)
    return out
