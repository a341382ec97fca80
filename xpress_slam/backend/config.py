"""Config of: keyframes, loop closure (candidates and verification) and the pose graph."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..config_base import Section


class KeyframeConfig(Section):
    """When a frame becomes a keyframe: every ``every_frames`` frames (by distance travelled too:
    ``loop_closure.KEYFRAME_EVERY_M``, off)."""

    every_frames: int = Field(5, ge=1, description="Every n-th frame is a keyframe (the paper queries every 5th).")


class LoopCandidateConfig(Section):
    """Which place-recognition results become loop candidates (the method is
    ``place_recognition.method``)."""

    top_k: int = Field(3, ge=1, description="Matches verified per keyframe query (and other session).")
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

    The search, ICP and gate internals are constants beside the code (``backend.verification``,
    ``backend.loop_closure``); distances in pixels are radar pixels of the frame's resolution, so they
    serve 3.25 m and 0.8 m radars alike.
    """

    translation_search_m: float = Field(1000.0, ge=0.0, description="Half-width of a coarse translation search "
                                        "before ICP (0 = off).")
    """An occupancy correlation: two passes of one place can be hundreds of metres apart and the
    odometry hundreds of metres off."""
    local_map_min_views: int = Field(1, ge=1, description="Keep a local-map point seen in this many of its "
                                     "frames (1 = keep all).")
    """Seen: a point of that frame lies within ``loop_closure.LOCAL_MAP_VIEW_PX`` (plus ``local_map_view_deg``)
    once the frames are laid on each other. 2 keeps what persists from one antenna turn to the next (land,
    moored vessels) and drops sea spikes, which live about a second: in a rough sea they diluted the overlap
    of true loops below the gate (docs/weather.md, section 4). Capped at the frames the local map has."""
    local_map_view_deg: float = Field(0.0, ge=0.0, description="A point is seen in another frame also within "
                                      "the arc of this angle at its range.")
    """The points of a far coast lie an azimuth bin apart (0.35 deg of the point extraction: 12 m at 2 km), so
    two turns' points of it are further apart than near the ship."""
    min_inlier_ratio: float = Field(0.5, ge=0.0, le=1.0, description="Overlap gate: inlier share of the points, "
                                    "the lower of both directions.")
    max_loop_distance_m: float | None = Field(None, gt=0.0, description="Opt-in cap on the offset between the two "
                                              "keyframes (None = off).")
    """None: a loop is judged by its geometry, and two passes hundreds of metres apart share most of
    what a 3 km radar sees."""
    max_correction_m: float = Field(30.0, ge=0.0, description="Plausibility: a loop may move the query from its "
                                    "odometry pose this much ...")
    max_correction_per_m: float = Field(0.10, ge=0.0, description="... plus this share of the distance travelled "
                                        "between the two frames.")
    """The odometry drifts 1-4 % along coasts but 9 % in open water on turns seen while the ship moves (the
    demo's route); at 5 % every right loop of that route after the open water was rejected as implausible.
    The yaw allowance is ``verification.MAX_CORRECTION_DEG`` plus ``MAX_CORRECTION_DEG_PER_KM``."""


class ConsistencyConfig(Section):
    """Set consistency of the verified loops: pairwise consistency maximisation (PCM) over all of them
    before the final optimisation; the loops kept are the largest set that can all be true together.
    Its noise model and chi-square quantile are constants in ``backend.consistency``."""

    enabled: bool = Field(True, description="False adds every verified loop (only the robust kernel guards).")


class PoseGraphConfig(Section):
    """Pose2 graph over every frame: prior, odometry between-factors, robust loop factors. The noise
    model's sigmas and the solver's stopping rule are constants in ``backend.pose_graph``."""

    loop_covariance: Literal["registration", "fixed"] = Field(
        "registration", description="Loop factor noise: its registration covariance or fixed sigmas.")
    """'registration': the Hessian of the verification's final ICP scaled by its residual
    (``xpress_slam.covariance``, calibrated by ``benchmarks/uncertainty.py``); 'fixed' and a loop without
    one (a caller that gives none): ``pose_graph.LOOP_SIGMA_XY_M`` / ``LOOP_SIGMA_YAW_DEG``."""
    robust_kernel: Literal["cauchy", "huber", "dcs", "gnc", "none"] = Field(
        "cauchy", description="Kernel on the loop factors; 'gnc' = graduated non-convexity (TLS).")
    """'gnc' runs graduated non-convexity (truncated least squares) over Gaussian loop factors; each
    kernel's width is ``pose_graph.DEFAULT_KERNEL_WIDTH``."""
    optimizer: Literal["lm", "isam2"] = Field("lm", description="Final solve: batch Levenberg-Marquardt or "
                                              "incremental iSAM2.")
    """iSAM2 is updated at every loop."""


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
    verification_workers: int = Field(1, ge=0, description="Processes verifying loop candidates beside the "
                                      "odometry (0 = in line).")
    """KISS-ICP holds the GIL, so threads would not overlap; results are taken in keyframe order, so
    the loops are the same as with 0 = in the main process, frame by frame."""
