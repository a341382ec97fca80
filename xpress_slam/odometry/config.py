"""Config of: scan-to-map odometry (KISS-ICP on radar points)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..config_base import Section


class OdometryConfig(Section):
    """Scan-to-map odometry (KISS-ICP on radar points): each frame's points are registered to a local
    voxel map of the earlier frames.

    Sizes left at ``None`` are derived from the radar's geometry (see ``RadarOdometry``): KISS-ICP's
    own defaults (voxel = max_range / 100, initial threshold 2 m) are tuned for lidar and leave an
    X-band estimate at zero motion. The image priors' internals are constants in ``odometry.priors``.
    """

    voxel_size_m: float | None = Field(None, gt=0, description="Map voxel; None = 4 x the image resolution (13 m "
                                       "on MOANA Island).")
    """About the azimuth spacing of points at mid range."""
    max_points_per_voxel: int = Field(8, ge=1, description="Map points kept per voxel.")
    map_max_distance_m: float | None = Field(None, gt=0, description="Map points farther from the ship are "
                                             "dropped; None = the radar's max range.")
    initial_threshold_m: float | None = Field(None, gt=0, description="Adaptive threshold before enough motion "
                                              "is seen; None = 3 x the resolution.")
    min_motion_m: float = Field(1.0, ge=0, description="Adaptive threshold: deviations below this are ignored.")
    min_threshold_m: float | None = Field(None, gt=0, description="Floor under the kernel sigma; None = the image "
                                          "resolution.")
    """No registration is finer than a pixel."""
    max_num_iterations: int = Field(300, ge=1, description="ICP iterations per frame (along a coast ICP converges "
                                    "slowly).")
    convergence_criterion: float = Field(1e-4, gt=0, description="ICP stops when the update is smaller.")
    rotation_min_peak_ratio: float = Field(2.0, ge=1.0, description="Use the yaw prior only when its "
                                           "correlation peak stands this far above the rest.")
    """The yaw prior cross-correlates consecutive polar images (``odometry.priors``)."""
    translation_prior: Literal["blend", "phase_correlation", "constant_velocity"] = Field(
        "blend", description="Initial translation: phase_correlation, constant_velocity or blend (their mean).")
    """'phase_correlation' of the previous frame with the current one turned back by the yaw prior,
    'constant_velocity', or 'blend' = their mean (their errors are independent). Without a motion
    model phase correlation is used."""
    deskew: bool = Field(True, description="Place each point at the pose its spoke was swept from (motion "
                         "during the turn).")
    """Under the constant-velocity motion: the antenna sweeps each bearing at another moment of its
    2.5 s turn, while the ship moves 15-20 m; nothing changes on images whose radar settings say
    they have no intra-scan motion."""
    min_points: int = Field(30, ge=3, description="Fewer points: the frame is degenerate (constant-velocity "
                            "prediction).")
    max_threads: int = Field(1, ge=0, description="KISS-ICP registration threads (0 = all cores).")
    max_unusable_share: float = Field(
        0.5, ge=0, le=1, description="A run fails when more of its frames than this are unreadable or degenerate.")
    """Its trajectory would be mostly constant-velocity guesses; it always fails when none is usable."""
