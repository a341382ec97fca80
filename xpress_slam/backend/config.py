"""Config of: keyframes, loop closure (candidates and verification) and the pose graph."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..config_base import Section


class KeyframeConfig(Section):
    """When a frame becomes a keyframe: every ``every_frames`` frames or ``every_m`` metres travelled."""

    every_frames: int = Field(5, ge=1)
    """The paper queries every 5th frame; 0 metres below keeps only this rule."""
    every_m: float = Field(0.0, ge=0.0)
    """Also a keyframe once the odometry has moved this far since the last one (0 = off)."""


class LoopCandidateConfig(Section):
    """Which place-recognition results become loop candidates (the method is
    ``place_recognition.method``)."""

    top_k: int = Field(3, ge=1)
    """Matches verified per keyframe query."""
    recent_window_frames: int = Field(50, ge=0)
    """Frames this close to the query are never candidates (they are odometry's job; 50 as the
    paper's place-recognition evaluation)."""
    min_score: float | None = None
    """Descriptor score below this is rejected without verification; None = the method's own default
    (each method's scores have their own scale: ``PlaceRecognizer.min_score``)."""
    odometry_radius_m: float = Field(500.0, ge=0.0)
    """Also a candidate: the earlier keyframe (outside the recent window) nearest by the odometry, when
    it is within this distance and not already a place-recognition match; verified last, only when
    the matches all fail (0 = off). The wide translation search makes a far or drifted guess usable."""


class VerificationConfig(Section):
    """Yaw guess from the polar images, then ICP between the two keyframes' local maps, then gates."""

    polar_n_azimuth: int = Field(720, ge=36)
    """Azimuth bins of the polar image used for the yaw guess (0.5 deg)."""
    polar_n_range: int = Field(64, ge=8)
    """Range bins of that polar image (coarse: the correlation is summed over range)."""
    yaw_hypotheses: int = Field(2, ge=1)
    """Correlation peaks tried as ICP initial yaw (the place descriptor gives none)."""
    use_odometry_guess: bool = True
    """Also try the odometry's relative pose as an initial guess."""
    translation_search_m: float = Field(1000.0, ge=0.0)
    """Half-width of a coarse translation search (occupancy correlation) before ICP (0 = off): two
    passes of one place can be hundreds of metres apart and the odometry hundreds of metres off."""
    translation_search_step_px: float = Field(6.0, gt=0.0)
    """Cell of the occupancy grids in radar pixels (coarse: ICP's wide stage pulls in the rest)."""
    translation_search_range_m: float = Field(2000.0, gt=0.0)
    """Only points this close take part in the coarse search (small grids, fast FFTs)."""
    yaw_search_deg: float = Field(6.0, ge=0.0)
    """Yaws within this of each hypothesis are tried in the translation search (parallax of the
    polar yaw guess when the two passes are apart)."""
    yaw_search_step_deg: float = Field(1.0, gt=0.0)
    local_map_frames: int = Field(3, ge=1)
    """Frames (the keyframe and the ones before it) merged into its local map."""
    voxel_size_px: float = Field(2.0, gt=0.0)
    """Voxel of the local maps and of ICP's fine stage, in radar pixels (distances below are in pixels
    of the frame's resolution so one config serves 3.25 m and 0.8 m radars)."""
    max_points: int = Field(4000, ge=100)
    """Local maps are subsampled to at most this many points."""
    icp_max_correspondence_px: float = Field(12.0, gt=0.0)
    """First ICP stage: large enough to pull in the residual error of the initial guess."""
    icp_fine_correspondence_px: float = Field(4.0, gt=0.0)
    """Second ICP stage: the final alignment and the inlier count use this distance."""
    icp_max_iterations: int = Field(100, ge=1)
    """Per stage; the wide stage from a guess tens of metres off needs many (30 left it short)."""
    icp_max_guesses: int = Field(2, ge=1)
    """Initial guesses refined by ICP (the best by a quick overlap count)."""
    icp_convergence: float = Field(1e-4, gt=0.0)
    inlier_distance_px: float = Field(3.0, gt=0.0)
    """A query point is an inlier when its nearest map point is this close."""
    min_constraint_ratio: float = Field(0.15, ge=0.0, le=1.0)
    """Conditioning gate: the smallest over the largest eigenvalue of the matched points' normal
    information (the translation Hessian of the point-to-plane fit) must reach this, so the fit pins
    the translation in both directions (a straight coast gives ~0)."""
    ambiguity_margin: float = Field(0.05, ge=0.0, le=1.0)
    """Rejected as ambiguous when another ICP solution more than ``ambiguity_distance_px`` away
    scores within this of the best overlap (a self-similar coast fits two ways)."""
    ambiguity_distance_px: float = Field(4.0, gt=0.0)
    min_inlier_ratio: float = Field(0.5, ge=0.0, le=1.0)
    """Overlap gate: fraction of the query's points that are inliers in both directions (the min)."""
    overlap_in_shared_view: bool = True
    """Count only the points the other keyframe could have seen (within its map's reach of its
    position) in the overlap, so two passes far apart are not penalised for the land only one sees."""
    max_rmse_px: float = Field(1.6, gt=0.0)
    """Residual gate: RMS distance of the inliers."""
    max_loop_distance_m: float | None = Field(None, gt=0.0)
    """Opt-in cap on the ICP offset between the two keyframes (None = off: a loop is judged by its
    geometry, and two passes hundreds of metres apart share most of what a 3 km radar sees)."""
    consistency_max_gap_frames: int = Field(0, ge=0)
    """Opt-in temporal confirmation: a verified loop is added only when the verified loop of a keyframe
    at most this many frames later agrees with it through the odometry (0 = off; the set-consistency
    step ``backend.consistency`` judges every loop against all the others instead)."""
    consistency_tolerance_px: float = Field(5.0, gt=0.0)
    """Agreement needed by that confirmation: translation difference plus yaw difference x 500 m, in
    radar pixels."""
    min_points: int = Field(50, ge=3)
    """Fewer points than this in either map: rejected as 'too few points'."""
    max_correction_m: float = Field(30.0, ge=0.0)
    """Plausibility: the loop may move the query from its odometry position by this much ..."""
    max_correction_per_m: float = Field(0.05, ge=0.0)
    """... plus this fraction of the distance travelled between the two frames (odometry drift)."""
    max_correction_deg: float = Field(10.0, ge=0.0)
    max_correction_deg_per_km: float = Field(5.0, ge=0.0)


class ConsistencyConfig(Section):
    """Set consistency of the verified loops: pairwise consistency maximisation (PCM) over all of them
    before the final optimisation; the loops kept are the largest set that can all be true together."""

    enabled: bool = True
    """False adds every verified loop (the robust kernel alone then guards the graph)."""
    chi2_quantile: float = Field(0.99, gt=0.0, lt=1.0)
    """Two loops are consistent when their cycle through the odometry is within this quantile of a
    chi-square with 3 degrees of freedom."""
    loop_sigma_xy_m: float = Field(3.0, gt=0.0)
    """Noise of a verified loop's translation (ICP is good to about a radar pixel)."""
    loop_sigma_yaw_deg: float = Field(0.5, gt=0.0)
    odometry_sigma_xy_m: float = Field(2.0, ge=0.0)
    """Odometry error of a relative pose: this constant ..."""
    odometry_sigma_per_m: float = Field(0.02, ge=0.0)
    """... plus this fraction of the distance travelled (a radar odometry drifts ~1-2 %) ..."""
    odometry_sigma_deg: float = Field(0.5, ge=0.0)
    odometry_sigma_deg_per_100m: float = Field(0.3, ge=0.0)
    """... and a heading error growing with the distance (which also moves the far end)."""


class PoseGraphConfig(Section):
    """Pose2 graph over every frame: prior, odometry between-factors, robust loop factors."""

    prior_sigma_xy_m: float = Field(0.01, gt=0.0)
    prior_sigma_yaw_deg: float = Field(0.01, gt=0.0)
    odom_sigma_xy_m: float = Field(0.5, gt=0.0)
    """Odometry noise of a step: this constant ..."""
    odom_sigma_xy_per_m: float = Field(0.02, ge=0.0)
    """... plus this fraction of the step's length (noise scaled with the motion)."""
    odom_sigma_yaw_deg: float = Field(0.05, gt=0.0)
    odom_sigma_yaw_deg_per_m: float = Field(0.002, ge=0.0)
    loop_sigma_xy_m: float = Field(3.0, gt=0.0)
    loop_sigma_yaw_deg: float = Field(0.5, gt=0.0)
    robust_kernel: Literal["cauchy", "huber", "dcs", "gnc", "none"] = "cauchy"
    """Kernel on the loop factors; 'gnc' runs graduated non-convexity (TLS) over Gaussian loops."""
    kernel_width: float | None = Field(None, gt=0.0)
    """Kernel parameter on the whitened loop residual; None = the kernel's default
    (Cauchy 5, Huber 3 sigmas; DCS phi 100 on the squared residual; GNC: inlier within 5 sigmas)."""
    optimizer: Literal["lm", "isam2"] = "lm"
    """Final solve: batch Levenberg-Marquardt or incremental iSAM2 (updated at every loop)."""
    max_iterations: int = Field(100, ge=1)
    relative_error_tol: float = Field(1e-6, gt=0.0)


class BackendConfig(Section):
    """Loop closure verification and the pose graph."""

    enabled: bool = True
    """False runs odometry only (the optimised trajectory then equals the odometry)."""
    keyframes: KeyframeConfig = Field(default_factory=KeyframeConfig)
    candidates: LoopCandidateConfig = Field(default_factory=LoopCandidateConfig)
    verification: VerificationConfig = Field(default_factory=VerificationConfig)
    consistency: ConsistencyConfig = Field(default_factory=ConsistencyConfig)
    pose_graph: PoseGraphConfig = Field(default_factory=PoseGraphConfig)
    prefetch_frames: bool = True
    """Read the next frame in a background thread while the current one is processed."""
    verification_workers: int = Field(1, ge=0)
    """Processes that verify loop candidates beside the odometry (KISS-ICP holds the GIL, so threads
    would not overlap); results are taken in keyframe order, so the loops are the same as with 0 =
    in the main process, frame by frame."""
