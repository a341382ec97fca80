"""Geometric verification of a loop candidate: yaw guess, coarse translation, ICP, then gates.

A place descriptor such as XPRESS is rotation invariant and says nothing of the relative pose, so:

1. **yaw**: circular cross-correlation of the two keyframes' polar images along azimuth
   (``radar.rotation``); the best ``YAW_HYPOTHESES`` peaks are each tried;
2. **translation**: for each yaw (and the odometry's), a coarse search over every shift within
   +-``translation_search_m`` (1 km) correlating the occupancy of the two point sets (FFT): two
   passes of one place can be hundreds of metres apart and the odometry hundreds of metres off;
3. **ICP**: KISS-ICP's ``Registration`` against a ``VoxelHashMap`` of the candidate's local map,
   a wide then a tight correspondence distance; the odometry's relative pose is one more guess;
4. **gates**, by geometry only: the overlap (inlier ratio, both directions, the min), the inlier RMS
   residual, conditioning (the matched surfaces must pin the translation in both directions: a
   straight coast alone leaves the along-shore offset free), ambiguity (no other ICP solution fits
   nearly as well elsewhere), and plausibility: the correction to the odometry must be what the
   odometry could have drifted over the distance travelled between the two frames. How far apart
   the two passes are is no gate (``max_loop_distance_m`` is an opt-in cap).

Every candidate gets a ``VerificationResult`` with its scores, the decision and the reason.
Pure maths: no files, no plots.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np
import scipy.fft
from kiss_icp.mapping import VoxelHashMap
from kiss_icp.registration import Registration
from scipy.spatial import cKDTree

from ..covariance import position_sigma_m, registration_covariance, surface_normals
from ..geometry import (points_to_3d, pose_distance, relative_pose, se2, se2_params, se2_to_se3, se3_to_se2,
                        transform_points, wrap_angle)
from ..radar.rotation import azimuth_spectrum, rotation_from_spectra
from .config import VerificationConfig

AMBIGUITY_LEVER_M = 1000.0
"""Rival fits are compared by translation plus yaw times this lever (m)."""

POLAR_N_AZIMUTH = 720
"""Azimuth bins of the keyframes' polar images of the yaw guess (0.5 deg)."""
POLAR_N_RANGE = 64
"""Range bins of those images (coarse: the yaw guess sums them over range)."""
YAW_HYPOTHESES = 2
"""Correlation peaks of the polar images tried as ICP's initial yaw (the place descriptor gives no yaw)."""
USE_ODOMETRY_GUESS = True
"""The odometry's relative pose, when the caller gives one, is one more guess."""
TRANSLATION_SEARCH_STEP_PX = 6.0
"""Cell (radar pixels) of the coarse translation search's occupancy grids: coarse, ICP refines."""
TRANSLATION_SEARCH_RANGE_M = 2000.0
"""Only points this close to their keyframe take part in the translation search (small, fast FFTs)."""
YAW_SEARCH_DEG = 6.0
"""Yaws within this of each hypothesis are searched too: parallax of the polar yaw guess when the two
passes are apart."""
YAW_SEARCH_STEP_DEG = 1.0
"""Step of that yaw search."""
VOXEL_SIZE_PX = 2.0
"""Voxel (radar pixels) of the local maps and of ICP's fine stage."""
ICP_MAX_CORRESPONDENCE_PX = 12.0
"""First ICP stage's correspondence distance: pulls in the guess's residual error."""
ICP_FINE_CORRESPONDENCE_PX = 4.0
"""Second ICP stage's: final alignment and the registration covariance."""
ICP_MAX_ITERATIONS = 100
"""Iterations per ICP stage: the wide stage from a guess tens of metres off needs many (30 left it short)."""
ICP_MAX_GUESSES = 2
"""Initial guesses refined by ICP (the best by a quick overlap count)."""
ICP_CONVERGENCE = 1e-4
"""ICP stops when its update is smaller."""
INLIER_DISTANCE_PX = 3.0
"""A point is an inlier when its nearest point of the other map is this close (radar pixels)."""
MIN_CONSTRAINT_RATIO = 0.15
"""Conditioning gate: smallest / largest eigenvalue of the fit's translation information. The point-to-plane
Hessian must pin the translation in both directions (a straight coast gives ~0)."""
AMBIGUITY_MARGIN = 0.05
"""Ambiguous when another ICP solution, more than ``AMBIGUITY_DISTANCE_PX`` away, scores within this of the
best overlap (a self-similar coast fits two ways)."""
AMBIGUITY_DISTANCE_PX = 4.0
"""How far (radar pixels, translation plus yaw x ``AMBIGUITY_LEVER_M``) a rival solution must be to count."""
OVERLAP_IN_SHARED_VIEW = True
"""Count the overlap only over points the other keyframe could see (within its map's reach of its position),
so two passes far apart are not penalised for the land only one sees."""
MAX_RMSE_PX = 1.6
"""Residual gate: RMS distance (radar pixels) of the inliers."""
MIN_POINTS = 50
"""Fewer points in either map: rejected as 'too few points'."""
MAX_CORRECTION_DEG = 10.0
"""Plausibility: a loop may turn the query from its odometry pose this much ..."""
MAX_CORRECTION_DEG_PER_KM = 5.0
"""... plus this much per km travelled between the two frames."""

LOOP_COVARIANCE_SCALE = 100.0
"""The registration covariance of a loop (``loop_covariance``) times this is the loop factor's: the
Hessian treats every point's residual as independent, radar points are not (a coast's echoes share
its errors, and the local maps their frames' alignment). Calibrated against the simulator's truth by
``benchmarks/uncertainty.py``: the right loops' median squared Mahalanobis distance over the
chi-square median of 3 dof was 61 on single_island (56 loops), 130 on complex_island (95) and 229
on the demo (9) at a scale of 1 (docs/loop_closure.md, "Uncertainty")."""

log = logging.getLogger(__name__)

ACCEPTED = "accepted"
REJECTED = "rejected"


@dataclass
class KeyframeData:
    """What verification keeps of a keyframe: its local map and its coarse polar image."""

    frame_id: int
    points: np.ndarray
    """(N, 2) local map in the keyframe's vessel frame, metres."""
    polar: np.ndarray
    """(n_azimuth, n_range) uint8 polar image of the keyframe (yaw guess)."""
    resolution_m: float = 3.25
    """Metres per pixel of the radar frame (the verification's distances are in pixels)."""
    spectrum: np.ndarray | None = field(default=None, repr=False)

    def azimuth_spectrum(self) -> np.ndarray:
        """The polar image's azimuth FFT (``spectrum`` if set; not cached: it is 4x the image's size)."""
        return self.spectrum if self.spectrum is not None else azimuth_spectrum(self.polar)


@dataclass
class VerificationResult:
    """The outcome of verifying one candidate (every field is recorded in loops.csv)."""

    accepted: bool
    reason: str
    gate: str = ""
    """The gate that decided: 'verified', or the first failed one ('too few points', 'coarse overlap',
    'overlap', 'residual', 'degenerate', 'ambiguous', 'too far apart', 'implausible', and later in the
    chain 'descriptor', 'unconfirmed', 'inconsistent')."""
    relative: np.ndarray | None = None
    """3x3 pose of the query keyframe in the candidate's frame (inv(T_cand) @ T_query) from ICP."""
    yaw_guess_rad: float = float("nan")
    yaw_peak_ratio: float = float("nan")
    hypothesis: str = ""
    """Which initial guess won ('yaw0', 'yaw1', ..., 'odometry')."""
    inlier_ratio: float = 0.0
    rmse_m: float = float("nan")
    n_query_points: int = 0
    n_candidate_points: int = 0
    constraint_ratio: float = float("nan")
    """Smallest / largest eigenvalue of the inliers' normal information (0 = slides along a line)."""
    correction_m: float = float("nan")
    """Distance between the ICP and the odometry relative poses."""
    correction_deg: float = float("nan")
    allowed_correction_m: float = float("nan")
    covariance: np.ndarray | None = None
    """3x3 covariance of ``relative`` in its local coordinates (gtsam Pose2's), from the final ICP stage's
    correspondences (``loop_covariance``): what the loop factor carries."""

    @property
    def sigma_m(self) -> float:
        """Standard deviation of ``relative``'s translation along its worst direction (m; NaN without one)."""
        return float("nan") if self.covariance is None else float(position_sigma_m(self.covariance))

    @property
    def decision(self) -> str:
        return ACCEPTED if self.accepted else REJECTED


def yaw_hypotheses(spec_a: np.ndarray, spec_b: np.ndarray, n_azimuth: int, n: int,
                   min_separation_deg: float = 10.0) -> list[tuple[float, float]]:
    """The n best yaws of b relative to a (CCW, radians) with their peak ratios, best first.

    The first is ``radar.rotation``'s sub-bin estimate; the others are the next correlation peaks at
    least ``min_separation_deg`` away (a symmetric coastline can put the true yaw second).
    """
    best = rotation_from_spectra(spec_a, spec_b, n_azimuth)
    out = [(best.yaw_rad, best.peak_ratio)]
    corr = best.correlation
    if n <= 1:
        return out
    rest = np.abs(corr).mean() + 1e-12
    is_peak = (corr >= np.roll(corr, 1)) & (corr >= np.roll(corr, -1))
    sep = int(np.ceil(min_separation_deg / 360.0 * n_azimuth))
    taken = [int(round(best.yaw_rad / (2 * np.pi) * n_azimuth)) % n_azimuth]
    for k in np.argsort(-corr):
        if len(out) >= n:
            break
        if not is_peak[k]:
            continue
        if any(min((k - t) % n_azimuth, (t - k) % n_azimuth) < sep for t in taken):
            continue
        taken.append(int(k))
        shift = k if k <= n_azimuth / 2 else k - n_azimuth
        out.append((float(shift * 2 * np.pi / n_azimuth), float(corr[k] / rest)))
    return out


class OccupancyCorrelator:
    """Coarse translation search against one target point set: occupancy grids correlated by FFT.

    The target's grid and spectrum are made once, so many (yaw-rotated) sources cost one FFT each.
    """

    def __init__(self, target: np.ndarray, half_width_m: float, step_m: float):
        self.step_m, self.pad = float(step_m), int(np.ceil(half_width_m / step_m)) + 1
        target = np.asarray(target, float).reshape(-1, 2)
        radius = float(np.abs(target).max()) if len(target) else 1.0
        self.lo = np.full(2, -radius - self.pad * self.step_m)
        n = int(np.ceil(2 * (radius + self.pad * self.step_m) / self.step_m)) + 1
        self.shape = (scipy.fft.next_fast_len(n + self.pad),) * 2
        g = self._grid(target)
        # dilate the target by one cell so a shift off by a fraction of a cell still scores
        g = np.maximum.reduce([np.roll(np.roll(g, dx, 0), dy, 1) for dx in (-1, 0, 1) for dy in (-1, 0, 1)])
        self._spectrum = scipy.fft.rfft2(g)

    def _grid(self, p: np.ndarray) -> np.ndarray:
        g = np.zeros(self.shape, np.float32)
        ij = np.floor((p - self.lo) / self.step_m).astype(np.int64)
        ok = np.all((ij >= 0) & (ij < self.shape[0]), axis=1)
        g[ij[ok, 0], ij[ok, 1]] = 1.0
        return g

    def search(self, source: np.ndarray) -> tuple[np.ndarray, float]:
        """The shift t (2,) within the half-width that best lays ``source + t`` on the target, and the
        fraction of source cells landing on occupied target cells there."""
        gs = self._grid(np.asarray(source, float).reshape(-1, 2))
        total = float(gs.sum())
        if total == 0:
            return np.zeros(2), 0.0
        corr = scipy.fft.irfft2(self._spectrum * np.conj(scipy.fft.rfft2(gs)), s=self.shape)
        k = self.pad - 1
        window = np.concatenate([corr[: k + 1], corr[-k:]], axis=0)
        window = np.concatenate([window[:, : k + 1], window[:, -k:]], axis=1)
        i, j = np.unravel_index(int(np.argmax(window)), window.shape)
        di = i if i <= k else i - window.shape[0]
        dj = j if j <= k else j - window.shape[1]
        return np.array([di, dj], float) * self.step_m, float(window[i, j] / total)


def translation_search(target: np.ndarray, source: np.ndarray, half_width_m: float,
                       step_m: float) -> tuple[np.ndarray, float]:
    """The shift t (2,) within +-half_width_m that best lays ``source + t`` on ``target`` (and its score)."""
    if len(target) == 0 or len(source) == 0 or half_width_m <= 0:
        return np.zeros(2), 0.0
    return OccupancyCorrelator(target, half_width_m, step_m).search(source)


class LoopVerifier:
    """Verifies loop candidates between keyframes (see the module docstring)."""

    def __init__(self, config: VerificationConfig | None = None):
        self.config = config or VerificationConfig()
        self._registration = Registration(max_num_iterations=ICP_MAX_ITERATIONS,
                                          convergence_criterion=ICP_CONVERGENCE, max_num_threads=1)

    def _voxel_maps(self, points: np.ndarray, px_m: float) -> list[tuple[VoxelHashMap, float]]:
        """(map, correspondence distance) per ICP stage. KISS-ICP looks for neighbours in the adjacent
        voxels only, so the wide stage needs voxels about half its distance."""
        out = []
        for dist, voxel in ((ICP_MAX_CORRESPONDENCE_PX * px_m, ICP_MAX_CORRESPONDENCE_PX * px_m / 2.0),
                            (ICP_FINE_CORRESPONDENCE_PX * px_m, VOXEL_SIZE_PX * px_m)):
            vmap = VoxelHashMap(voxel_size=voxel, max_distance=1e9, max_points_per_voxel=5)
            vmap.add_points(points_to_3d(points))
            out.append((vmap, dist))
        return out

    def _icp(self, source: np.ndarray, maps: list[tuple[VoxelHashMap, float]], guess: np.ndarray) -> np.ndarray:
        """ICP of ``source`` onto the maps stage by stage from the 3x3 guess -> 3x3."""
        src = points_to_3d(source)
        pose = se2_to_se3(guess)
        for vmap, dist in maps:
            pose = self._registration.align_points_to_map(src, vmap, pose, dist, dist / 3.0)
        return se3_to_se2(np.asarray(pose))

    def overlap(self, target_tree: cKDTree, target: np.ndarray, source: np.ndarray,
                relative: np.ndarray, d_in: float) -> tuple[float, float]:
        """(inlier ratio, inlier RMS m) of ``source`` moved by ``relative`` against ``target``.

        The ratio is the min over both directions, so a small map lying inside a big one does not pass.
        With ``OVERLAP_IN_SHARED_VIEW`` only the points the other keyframe could have seen count (within
        its map's reach of its position): two passes far apart each see land the other cannot, which says
        nothing about whether the shared part fits.
        """
        moved = transform_points(relative, source)
        d_s, _ = target_tree.query(moved, distance_upper_bound=d_in)
        ok_s = np.isfinite(d_s)
        d_t, _ = cKDTree(moved).query(target, distance_upper_bound=d_in)
        ok_t = np.isfinite(d_t)
        if OVERLAP_IN_SHARED_VIEW and len(source) and len(target):
            in_s = np.hypot(moved[:, 0], moved[:, 1]) <= np.hypot(target[:, 0], target[:, 1]).max()
            shifted = target - relative[:2, 2]
            in_t = np.hypot(shifted[:, 0], shifted[:, 1]) <= np.hypot(source[:, 0], source[:, 1]).max()
            if min(in_s.sum(), in_t.sum()) < MIN_POINTS:
                return 0.0, float("nan")
            ok_s_view, ok_t = ok_s[in_s], ok_t[in_t]
        else:
            ok_s_view = ok_s
        ratio = min(ok_s_view.mean(), ok_t.mean())
        rmse = float(np.sqrt(np.mean(d_s[ok_s] ** 2))) if ok_s.any() else float("nan")
        return float(ratio), rmse

    def verify(self, candidate: KeyframeData, query: KeyframeData, odometry_relative: np.ndarray | None = None,
               travelled_m: float = 0.0) -> VerificationResult:
        """Verify that ``query`` revisits ``candidate``.

        odometry_relative: inv(T_cand) @ T_query from the current trajectory estimate, for the
        plausibility gate and as one more initial guess; travelled_m: distance travelled between them.
        """
        odom = None if odometry_relative is None else np.asarray(odometry_relative, float)
        res = VerificationResult(False, "", n_query_points=len(query.points),
                                 n_candidate_points=len(candidate.points))
        if min(len(query.points), len(candidate.points)) < MIN_POINTS:
            res.reason = res.gate = "too few points"
            return res
        guesses = self._initial_guesses(candidate, query, odom, res)
        tree = cKDTree(candidate.points)
        guesses = self._best_guesses(tree, query, guesses, candidate.resolution_m, res)
        if not guesses:
            return res
        rivals = self._refine(candidate, query, tree, guesses, res)
        self._correction(odom, travelled_m, res)
        self._gate(res, rivals, odom, travelled_m, float(candidate.resolution_m))
        return res

    def _initial_guesses(self, candidate: KeyframeData, query: KeyframeData, odom: np.ndarray | None,
                         res: VerificationResult) -> list[tuple[str, np.ndarray]]:
        """(name, 3x3 guess) per yaw hypothesis of the polar images (and the odometry's yaw), each with
        the translation of the coarse search; then the odometry's relative pose itself."""
        c = self.config
        hyps = yaw_hypotheses(candidate.azimuth_spectrum(), query.azimuth_spectrum(), candidate.polar.shape[0],
                              YAW_HYPOTHESES)
        res.yaw_guess_rad, res.yaw_peak_ratio = hyps[0]
        near_c = _within(candidate.points, TRANSLATION_SEARCH_RANGE_M)
        near_q = _within(query.points, TRANSLATION_SEARCH_RANGE_M)
        px_m = float(candidate.resolution_m)
        correlator = (OccupancyCorrelator(near_c, c.translation_search_m, TRANSLATION_SEARCH_STEP_PX * px_m)
                      if c.translation_search_m > 0 and len(near_c) and len(near_q) else None)
        starts = [(f"yaw{k}", yaw0) for k, (yaw0, _) in enumerate(hyps)]
        if USE_ODOMETRY_GUESS and odom is not None:
            # the odometry's heading is good to a few degrees even when its position is far off
            starts.append(("odometry yaw", float(se2_params(odom)[2])))
        guesses = [(name, se2(0.0, 0.0, yaw0) if correlator is None else self._search(correlator, near_q, yaw0))
                   for name, yaw0 in starts]
        if USE_ODOMETRY_GUESS and odom is not None:
            guesses.append(("odometry", odom))
        return guesses

    def _search(self, correlator: OccupancyCorrelator, near_q: np.ndarray, yaw0: float) -> np.ndarray:
        """The best coarse pose about one yaw hypothesis: parallax biases the polar yaw by a few degrees
        when the two passes are apart, so yaw is searched around it jointly with the translation."""
        best_score, best_guess = -1.0, None
        for dyaw in np.deg2rad(np.arange(-YAW_SEARCH_DEG, YAW_SEARCH_DEG + 1e-9, YAW_SEARCH_STEP_DEG)):
            yaw = yaw0 + dyaw
            t, score = correlator.search(transform_points(se2(0.0, 0.0, yaw), near_q))
            if score > best_score:
                best_score, best_guess = score, se2(t[0], t[1], yaw)
        return best_guess

    def _best_guesses(self, tree: cKDTree, query: KeyframeData, guesses: list[tuple[str, np.ndarray]],
                      px_m: float, res: VerificationResult) -> list[tuple[str, np.ndarray]]:
        """The ``ICP_MAX_GUESSES`` guesses with the best quick overlap; none (the 'coarse overlap' gate)
        when even the best overlaps less than the gate at three times the inlier distance (it will not
        pass after ICP, the costly step)."""
        c = self.config
        wide = 3.0 * INLIER_DISTANCE_PX * float(px_m)
        pre = np.array([np.isfinite(tree.query(transform_points(g, query.points), distance_upper_bound=wide)[0]).mean()
                        for _, g in guesses])
        if pre.max() < c.min_inlier_ratio:
            res.inlier_ratio = float(pre.max())
            res.reason = f"coarse overlap {pre.max():.2f} < {c.min_inlier_ratio:.2f}"
            res.gate = "coarse overlap"
            return []
        return [guesses[k] for k in np.argsort(pre)[::-1][: ICP_MAX_GUESSES]]

    def _refine(self, candidate: KeyframeData, query: KeyframeData, tree: cKDTree,
                guesses: list[tuple[str, np.ndarray]], res: VerificationResult) -> list[tuple]:
        """ICP from each guess; the best overlap's solution goes into ``res``. Returns its rivals: other
        solutions as good within ``AMBIGUITY_MARGIN`` but more than ``AMBIGUITY_DISTANCE_PX`` away."""
        px_m = float(candidate.resolution_m)
        maps = self._voxel_maps(candidate.points, px_m)
        solutions = []
        for name, guess in guesses:
            rel = self._icp(query.points, maps, guess)
            ratio, rmse = self.overlap(tree, candidate.points, query.points, rel, INLIER_DISTANCE_PX * px_m)
            solutions.append((name, rel, ratio, rmse))
        name, rel, ratio, rmse = max(solutions, key=lambda s: s[2])
        res.hypothesis, res.relative, res.inlier_ratio, res.rmse_m = name, rel, ratio, rmse
        res.constraint_ratio = constraint_ratio(candidate.points, tree, transform_points(rel, query.points),
                                                INLIER_DISTANCE_PX * px_m)
        res.covariance = loop_covariance(candidate.points, tree, query.points, rel, ICP_FINE_CORRESPONDENCE_PX * px_m)
        return [s for s in solutions if s[2] >= ratio - AMBIGUITY_MARGIN and
                pose_distance(s[1], rel, AMBIGUITY_LEVER_M) > AMBIGUITY_DISTANCE_PX * px_m]

    def _correction(self, odom: np.ndarray | None, travelled_m: float, res: VerificationResult) -> None:
        """How far the loop moves the query from where the odometry has it, and how far it may."""
        if odom is None:
            return
        c = self.config
        err = se2_params(relative_pose(odom, res.relative))
        res.correction_m = float(np.hypot(err[0], err[1]))
        res.correction_deg = float(np.rad2deg(abs(wrap_angle(err[2]))))
        res.allowed_correction_m = c.max_correction_m + c.max_correction_per_m * travelled_m

    def _gate(self, res: VerificationResult, rivals: list[tuple], odom: np.ndarray | None, travelled_m: float,
              px_m: float) -> None:
        """The gates in order; the first failed one decides (else 'verified')."""
        c = self.config
        ratio, rmse, rel = res.inlier_ratio, res.rmse_m, res.relative
        allowed_deg = MAX_CORRECTION_DEG + MAX_CORRECTION_DEG_PER_KM * travelled_m / 1000.0
        distance = float(np.hypot(rel[0, 2], rel[1, 2]))
        if ratio < c.min_inlier_ratio:
            res.gate, res.reason = "overlap", f"overlap {ratio:.2f} < {c.min_inlier_ratio:.2f}"
        elif not np.isfinite(rmse) or rmse > MAX_RMSE_PX * px_m:
            res.gate, res.reason = "residual", f"residual {rmse:.2f} m > {MAX_RMSE_PX * px_m:.2f} m"
        elif res.constraint_ratio < MIN_CONSTRAINT_RATIO:
            res.gate = "degenerate"
            res.reason = f"degenerate: constraint ratio {res.constraint_ratio:.2f} < {MIN_CONSTRAINT_RATIO:.2f}"
        elif rivals:
            res.gate = "ambiguous"
            away_m = pose_distance(rivals[0][1], rel, AMBIGUITY_LEVER_M)
            res.reason = (f"ambiguous: {rivals[0][0]} fits {away_m:.0f} m away "
                          f"with overlap {rivals[0][2]:.2f}")
        elif c.max_loop_distance_m is not None and distance > c.max_loop_distance_m:
            res.gate, res.reason = "too far apart", f"too far apart: {distance:.0f} m > {c.max_loop_distance_m:.0f} m"
        elif odom is not None and res.correction_m > res.allowed_correction_m:
            res.gate = "implausible"
            res.reason = f"implausible: moves {res.correction_m:.0f} m > {res.allowed_correction_m:.0f} m"
        elif odom is not None and res.correction_deg > allowed_deg:
            res.gate = "implausible"
            res.reason = f"implausible: turns {res.correction_deg:.1f} deg > {allowed_deg:.1f} deg"
        else:
            res.accepted, res.gate = True, "verified"
            res.reason = f"verified {distance:.0f} m apart"


def align_onto(target: np.ndarray, sources: list[np.ndarray], guesses: list[np.ndarray],
               correspondence_m: float) -> list[np.ndarray]:
    """ICP (KISS-ICP's point-to-point registration) of each (N, 2) source onto ``target`` (one voxel map)
    from its 3x3 guess, correspondences within ``correspondence_m`` -> 3x3 pose of each source in the
    target's frame (the guess where either set has fewer than 3 points)."""
    if len(target) < 3 or correspondence_m <= 0:
        return [np.asarray(g, float) for g in guesses]
    vmap = VoxelHashMap(voxel_size=correspondence_m / 1.5, max_distance=1e9, max_points_per_voxel=5)
    vmap.add_points(points_to_3d(target))
    registration = Registration(max_num_iterations=100, convergence_criterion=1e-4, max_num_threads=1)
    return [np.asarray(g, float) if len(src) < 3 else
            se3_to_se2(np.asarray(registration.align_points_to_map(points_to_3d(src), vmap, se2_to_se3(g),
                                                                   correspondence_m, correspondence_m / 3.0)))
            for src, g in zip(sources, guesses)]


def persistent_points(parts: list[np.ndarray], radius_m: float, min_views: int,
                      radius_per_m: float = 0.0) -> list[np.ndarray]:
    """Which points of each (N, 2) part (frames laid on each other) persist: a boolean mask per part, True
    where at least ``min_views`` parts - the point's own included - hold a point within ``radius_m`` plus
    ``radius_per_m`` times the point's range (its distance from the origin) of it.

    ``min_views`` is capped at the number of parts. A sea spike lives about a second, less than an antenna
    turn, so it is in one frame only; land and moored vessels are in every frame. The radius may grow with
    range as the spacing of the points along a far coast does (one azimuth bin).
    """
    parts = [np.asarray(p, float).reshape(-1, 2) for p in parts]
    need = min(int(min_views), len(parts))
    if need <= 1:
        return [np.ones(len(p), bool) for p in parts]
    trees = [cKDTree(p) if len(p) else None for p in parts]
    masks = []
    for i, p in enumerate(parts):
        radius = radius_m + radius_per_m * np.hypot(p[:, 0], p[:, 1])
        views = np.ones(len(p), np.int64)
        for j, tree in enumerate(trees):
            if j != i and tree is not None and len(p):
                views += tree.query(p, distance_upper_bound=float(radius.max()) + 1e-9)[0] <= radius
        masks.append(views >= need)
    return masks


def constraint_ratio(target: np.ndarray, tree: cKDTree, moved_source: np.ndarray, inlier_m: float,
                     k: int = 8) -> float:
    """How well the matched points pin the translation: the smallest over the largest eigenvalue of
    sum(n n^T) over the inliers' local surface normals (from the target's k nearest points).

    Near 0 when every matched surface is parallel (a straight coast: the scans slide along it and
    any shift along the coast fits as well as the true one), near 1 when they face all ways.
    """
    d, _ = tree.query(moved_source, distance_upper_bound=inlier_m)
    pts = moved_source[np.isfinite(d)]
    if len(pts) < k or len(target) < k:
        return 0.0
    normals = surface_normals(target, pts, k, tree)
    info = normals.T @ normals
    ev = np.linalg.eigvalsh(info)
    return float(ev[0] / max(ev[1], 1e-12))


def loop_covariance(target: np.ndarray, tree: cKDTree, source: np.ndarray, relative: np.ndarray,
                    correspondence_m: float, k: int = 8) -> np.ndarray | None:
    """The covariance of a loop's ICP pose ``relative`` (source -> target frame): the point-to-line
    ``registration_covariance`` of the source points' nearest target points within ``correspondence_m``
    (the final ICP stage's), the normals from the target's ``k`` nearest points, times
    ``LOOP_COVARIANCE_SCALE``. None with fewer than ``k`` correspondences."""
    d, idx = tree.query(transform_points(relative, source), distance_upper_bound=correspondence_m)
    ok = np.isfinite(d)
    if ok.sum() < k or len(target) < k:
        return None
    matched = target[idx[ok]]
    normals = surface_normals(target, matched, k, tree)
    return LOOP_COVARIANCE_SCALE * registration_covariance(source[ok], matched, relative, normals)


def _within(points: np.ndarray, range_m: float) -> np.ndarray:
    p = np.asarray(points, float).reshape(-1, 2)
    return p[np.hypot(p[:, 0], p[:, 1]) <= range_m]


