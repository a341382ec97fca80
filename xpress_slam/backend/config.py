"""Config of: keyframes, loop closure (candidates and verification) and the pose graph."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..config_base import Section


class KeyframeConfig(Section):
    """When a frame becomes a keyframe: every ``every_frames`` frames or ``every_m`` metres travelled."""

    every_frames: int = Field(5, ge=1, description="Every n-th frame is a keyframe (the paper queries every 5th).")
    every_m: float = Field(0.0, ge=0.0, description="Also a keyframe after this much odometry travel (0 = off).")


class LoopCandidateConfig(Section):
    """Which place-recognition results become loop candidates (the method is
    ``place_recognition.method``)."""

    top_k: int = Field(3, ge=1, description="Matches verified per keyframe query.")
    recent_window_frames: int = Field(50, ge=0, description="Frames this close to the query are never "
                                      "candidates (odometry's job).")
    """50 as the paper's place-recognition evaluation."""
    min_score: float | None = Field(None, description="Scores below this are not verified; None = the "
                                    "method's own threshold.")
    """Each method's scores have their own scale (``PlaceRecognizer.min_score``: every default lets all
    matches through to the geometric verification)."""
    odometry_radius_m: float = Field(500.0, ge=0.0, description="Also try the keyframe nearest by odometry "
                                     "within this distance (0 = off).")
    """The earlier keyframe (outside the recent window) nearest by the odometry, when it is within
    this distance and not already a place-recognition match; verified last, only when the matches
    all fail. The wide translation search makes a far or drifted guess usable."""


class VerificationConfig(Section):
    """Yaw guess from the polar images, then ICP between the two keyframes' local maps, then gates.

    Distances in pixels are radar pixels of the frame's resolution, so one config serves 3.25 m and
    0.8 m radars.
    """

    polar_n_azimuth: int = Field(720, ge=36, description="Azimuth bins of the polar image of the yaw guess "
                                 "(0.5 deg).")
    polar_n_range: int = Field(64, ge=8, description="Range bins of that image (coarse: summed over range).")
    yaw_hypotheses: int = Field(2, ge=1, description="Correlation peaks tried as ICP's initial yaw.")
    """The place descriptor gives no yaw."""
    use_odometry_guess: bool = Field(True, description="Also try the odometry's relative pose as a guess.")
    translation_search_m: float = Field(1000.0, ge=0.0, description="Half-width of a coarse translation search "
                                        "before ICP (0 = off).")
    """An occupancy correlation: two passes of one place can be hundreds of metres apart and the
    odometry hundreds of metres off."""
    translation_search_step_px: float = Field(6.0, gt=0.0, description="Cell of the search's occupancy grids "
                                              "(coarse: ICP refines).")
    translation_search_range_m: float = Field(2000.0, gt=0.0, description="Only points this close take part in "
                                              "the search (fast FFTs).")
    yaw_search_deg: float = Field(6.0, ge=0.0, description="Yaws within this of each hypothesis are searched "
                                  "too.")
    """Parallax of the polar yaw guess when the two passes are apart."""
    yaw_search_step_deg: float = Field(1.0, gt=0.0, description="Step of that yaw search.")
    local_map_frames: int = Field(3, ge=1, description="Frames (the keyframe and those before it) in its local "
                                  "map.")
    local_map_align_px: float = Field(3.0, ge=0.0, description="ICP laying the local map's frames on the "
                                      "keyframe (0 = odometry poses).")
    """The odometry's frame-to-frame poses are good to a few tenths of a degree, which smears land 2 km away
    by metres; on turns seen while the ship moves (each deskewed by its own motion) that was enough to
    shift loops 10-30 m."""
    local_map_min_views: int = Field(1, ge=1, description="Keep a local-map point seen in this many of its "
                                     "frames (1 = keep all).")
    """Seen: a point of that frame lies within ``local_map_view_px`` once the frames are laid on each other.
    2 keeps what persists from one antenna turn to the next (land, moored vessels) and drops sea spikes,
    which live about a second: in a rough sea they diluted the overlap of true loops below the gate
    (docs/weather.md, section 4). Capped at the frames the local map has."""
    local_map_view_px: float = Field(3.0, gt=0.0, description="A point is seen in another frame when one of its "
                                     "points is this close ...")
    local_map_view_deg: float = Field(0.0, ge=0.0, description="... plus the arc of this angle at the point's "
                                      "range.")
    """The points of a far coast lie an azimuth bin apart (0.35 deg of the point extraction: 12 m at 2 km), so
    two turns' points of it are further apart than near the ship."""
    voxel_size_px: float = Field(2.0, gt=0.0, description="Voxel of the local maps and of ICP's fine stage.")
    max_points: int = Field(4000, ge=100, description="Local maps are subsampled to at most this many points.")
    icp_max_correspondence_px: float = Field(12.0, gt=0.0, description="First ICP stage: pulls in the guess's "
                                             "residual error.")
    icp_fine_correspondence_px: float = Field(4.0, gt=0.0, description="Second ICP stage: final alignment and "
                                              "inlier count.")
    icp_max_iterations: int = Field(100, ge=1, description="Iterations per ICP stage.")
    """The wide stage from a guess tens of metres off needs many (30 left it short)."""
    icp_max_guesses: int = Field(2, ge=1, description="Initial guesses refined by ICP (the best by a quick "
                                 "overlap count).")
    icp_convergence: float = Field(1e-4, gt=0.0, description="ICP stops when the update is smaller.")
    inlier_distance_px: float = Field(3.0, gt=0.0, description="A point is an inlier when its nearest map point "
                                      "is this close.")
    min_constraint_ratio: float = Field(0.15, ge=0.0, le=1.0, description="Conditioning gate: smallest / largest "
                                        "eigenvalue of the fit's information.")
    """The translation Hessian of the point-to-plane fit must pin the translation in both directions
    (a straight coast gives ~0)."""
    ambiguity_margin: float = Field(0.05, ge=0.0, le=1.0, description="Ambiguous when another solution scores "
                                    "within this of the best overlap.")
    """Only solutions more than ``ambiguity_distance_px`` away count (a self-similar coast fits two ways)."""
    ambiguity_distance_px: float = Field(4.0, gt=0.0, description="How far another ICP solution must be to make "
                                         "a loop ambiguous.")
    min_inlier_ratio: float = Field(0.5, ge=0.0, le=1.0, description="Overlap gate: inlier share of the points, "
                                    "the lower of both directions.")
    overlap_in_shared_view: bool = Field(True, description="Count overlap only over points the other keyframe "
                                         "could see.")
    """Points within its map's reach of its position, so two passes far apart are not penalised for the
    land only one sees."""
    max_rmse_px: float = Field(1.6, gt=0.0, description="Residual gate: RMS distance of the inliers.")
    max_loop_distance_m: float | None = Field(None, gt=0.0, description="Opt-in cap on the offset between the two "
                                              "keyframes (None = off).")
    """None: a loop is judged by its geometry, and two passes hundreds of metres apart share most of
    what a 3 km radar sees."""
    consistency_max_gap_frames: int = Field(0, ge=0, description="Opt-in: a loop needs a later agreeing loop "
                                            "within this many frames (0 = off).")
    """Temporal confirmation: a verified loop is added only when the verified loop of a keyframe at
    most this many frames later agrees with it through the odometry; the set-consistency step
    ``backend.consistency`` judges every loop against all the others instead."""
    consistency_tolerance_px: float = Field(5.0, gt=0.0, description="Agreement of that confirmation: "
                                            "translation + yaw x 500 m.")
    min_points: int = Field(50, ge=3, description="Fewer points in either map: rejected as 'too few points'.")
    max_correction_m: float = Field(30.0, ge=0.0, description="Plausibility: a loop may move the query from its "
                                    "odometry pose this much ...")
    max_correction_per_m: float = Field(0.10, ge=0.0, description="... plus this share of the distance travelled "
                                        "between the two frames.")
    """The odometry drifts 1-4 % along coasts but 9 % in open water on turns seen while the ship moves (the
    demo's route); at 5 % every right loop of that route after the open water was rejected as implausible."""
    max_correction_deg: float = Field(10.0, ge=0.0, description="Plausibility: a loop may turn the query this "
                                      "much ...")
    max_correction_deg_per_km: float = Field(5.0, ge=0.0, description="... plus this much per km travelled "
                                             "between the two frames.")


class ConsistencyConfig(Section):
    """Set consistency of the verified loops: pairwise consistency maximisation (PCM) over all of them
    before the final optimisation; the loops kept are the largest set that can all be true together."""

    enabled: bool = Field(True, description="False adds every verified loop (only the robust kernel guards).")
    chi2_quantile: float = Field(0.99, gt=0.0, lt=1.0, description="Two loops agree when their cycle is within "
                                 "this chi-square (3 dof) quantile.")
    """Their cycle through the odometry."""
    loop_covariance: Literal["registration", "fixed"] = Field(
        "fixed", description="A loop's noise in the cycles: its registration covariance or the sigmas below.")
    loop_sigma_xy_m: float = Field(3.0, gt=0.0, description="Noise of a verified loop's translation (ICP: about "
                                   "a radar pixel).")
    loop_sigma_yaw_deg: float = Field(0.5, gt=0.0, description="Noise of a verified loop's yaw.")
    odometry_sigma_xy_m: float = Field(2.0, ge=0.0, description="Odometry error of a relative pose: this constant "
                                       "...")
    odometry_sigma_per_m: float = Field(0.02, ge=0.0, description="... plus this share of the distance (radar "
                                        "odometry drifts 1-2 %) ...")
    odometry_sigma_deg: float = Field(0.5, ge=0.0, description="... and a heading error: this constant ...")
    odometry_sigma_deg_per_100m: float = Field(0.3, ge=0.0, description="... plus this per 100 m travelled.")
    """The heading error also moves the far end."""


class PoseGraphConfig(Section):
    """Pose2 graph over every frame: prior, odometry between-factors, robust loop factors."""

    prior_sigma_xy_m: float = Field(0.01, gt=0.0, description="Prior on the first pose: translation.")
    prior_sigma_yaw_deg: float = Field(0.01, gt=0.0, description="Prior on the first pose: yaw.")
    odom_sigma_xy_m: float = Field(0.5, gt=0.0, description="Odometry noise of a step: this constant ...")
    odom_sigma_xy_per_m: float = Field(0.02, ge=0.0, description="... plus this share of the step's length.")
    odom_sigma_yaw_deg: float = Field(0.05, gt=0.0, description="Odometry yaw noise of a step: this constant ...")
    odom_sigma_yaw_deg_per_m: float = Field(0.002, ge=0.0, description="... plus this per metre of the step.")
    loop_covariance: Literal["registration", "fixed"] = Field(
        "registration", description="Loop factor noise: its registration covariance or the sigmas below.")
    """'registration': the Hessian of the verification's final ICP scaled by its residual
    (``xpress_slam.covariance``, calibrated by ``benchmarks/uncertainty.py``); a loop without one
    (a caller that gives none) gets the fixed sigmas."""
    loop_sigma_xy_m: float = Field(3.0, gt=0.0, description="Fixed loop factor noise: translation.")
    loop_sigma_yaw_deg: float = Field(0.5, gt=0.0, description="Fixed loop factor noise: yaw.")
    robust_kernel: Literal["cauchy", "huber", "dcs", "gnc", "none"] = Field(
        "cauchy", description="Kernel on the loop factors; 'gnc' = graduated non-convexity (TLS).")
    """'gnc' runs graduated non-convexity (truncated least squares) over Gaussian loop factors."""
    kernel_width: float | None = Field(None, gt=0.0, description="Kernel parameter on the whitened residual; None "
                                       "= the kernel's default.")
    """Defaults: Cauchy 5, Huber 3 sigmas; DCS phi 100 on the squared residual; GNC: inlier within 5 sigmas."""
    optimizer: Literal["lm", "isam2"] = Field("lm", description="Final solve: batch Levenberg-Marquardt or "
                                              "incremental iSAM2.")
    """iSAM2 is updated at every loop."""
    marginals: bool = Field(True, description="Each optimised pose's marginal covariance "
                            "(optimized_covariance.csv).")
    max_iterations: int = Field(100, ge=1, description="Iterations of the batch solve.")
    relative_error_tol: float = Field(1e-6, gt=0.0, description="The solve stops when the error changes by less "
                                      "(relative).")


class BackendConfig(Section):
    """Loop closure verification and the pose graph."""

    enabled: bool = Field(True, description="False runs odometry only (the optimised trajectory is the "
                          "odometry).")
    keyframes: KeyframeConfig = Field(default_factory=KeyframeConfig, description="Which frames are keyframes "
                                      "(they query and are queried).")
    candidates: LoopCandidateConfig = Field(default_factory=LoopCandidateConfig,
                                            description="Which place-recognition matches become loop candidates.")
    verification: VerificationConfig = Field(default_factory=VerificationConfig,
                                             description="ICP between the two keyframes' local maps, then gates.")
    consistency: ConsistencyConfig = Field(default_factory=ConsistencyConfig,
                                           description="Set consistency (PCM) of the verified loops.")
    pose_graph: PoseGraphConfig = Field(default_factory=PoseGraphConfig,
                                        description="Pose graph over every frame (gtsam Pose2).")
    prefetch_frames: bool = Field(True, description="Read the next frame in a background thread.")
    verification_workers: int = Field(1, ge=0, description="Processes verifying loop candidates beside the "
                                      "odometry (0 = in line).")
    """KISS-ICP holds the GIL, so threads would not overlap; results are taken in keyframe order, so
    the loops are the same as with 0 = in the main process, frame by frame."""
