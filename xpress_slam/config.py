"""The whole configuration: one pydantic model with a section per stage.

A YAML file overrides only the fields it names; everything else keeps the defaults below, which
suit the MOANA X-band radar. ``xpress-slam dump-config`` prints the defaults, each field with its
one-line description as a comment; every run writes its effective config into its run folder.
docs/configuration.md describes the sections.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

import yaml
from pydantic import BaseModel, Field, ValidationError

from .backend.config import BackendConfig
from .config_base import Section, YamlMapping, deep_merge, read_yaml_mapping
from .datasets.config import DatasetConfig
from .errors import ConfigError
from .evaluation.config import EvaluationConfig
from .multisession.config import MultiSessionConfig
from .odometry.config import OdometryConfig
from .place_recognition.config import PlaceRecognitionConfig
from .radar.config import ClutterFilterConfig, PointsConfig


class XpressSlamConfig(Section):
    """Every stage's config section."""

    dataset: DatasetConfig = Field(default_factory=DatasetConfig,
                                   description="Reading a dataset: format, radar settings, per-format options.")
    clutter_filter: ClutterFilterConfig = Field(default_factory=ClutterFilterConfig,
                                                description="Shared clutter front-end applied to every frame "
                                                "(docs/weather.md).")
    points: PointsConfig = Field(default_factory=PointsConfig,
                                 description="Radar image -> 2-D points for the odometry.")
    odometry: OdometryConfig = Field(default_factory=OdometryConfig,
                                     description="Scan-to-map odometry (KISS-ICP on radar points).")
    place_recognition: PlaceRecognitionConfig = Field(default_factory=PlaceRecognitionConfig,
                                                      description="Place recognition: the loop-candidate method "
                                                      "and its settings.")
    backend: BackendConfig = Field(default_factory=BackendConfig,
                                   description="Keyframes, loop closure and the pose graph.")
    evaluation: EvaluationConfig = Field(default_factory=EvaluationConfig,
                                         description="Metrics against GPS and ground truth.")
    multi_session: MultiSessionConfig = Field(default_factory=MultiSessionConfig,
                                              description="Joining sessions and relocalising in a map.")


MOVED_KEYS = {
    "place_recognition.evaluation": "evaluation.place_recognition",
    "points.invert_intensity": "dataset.inverted",
}
"""Keys that have moved (by dotted path, a section moves with its fields): a file naming the old one is an error
naming the new one."""


def constant(name: str, module: str) -> str:
    """Where a removed setting went: ``the constant NAME in xpress_slam.module``."""
    return f"the constant {name} in xpress_slam.{module}"


PR_SWEEP_GRID = ("a file of its own, the pr-eval ablation grid: pr-eval --sweep-grid FILE "
                 "(configs/pr_sensitivity.yaml)")
REMOVED_KEYS = {
    **{f"odometry.{k}": ("the odometry estimates each turn's motion during the antenna's turn from its points; "
                        "there is no separate deskew stage to set (docs/odometry.md)")
       for k in ("deskew_iterations", "deskew_lag_frames", "deskew_prior")},
    **{f"odometry.{k}": ("every turn is judged before it is believed (odometry/turn_judge.py, "
                        "MAX_YAW_JUMP_DEG / MAX_TRANSLATION_JUMP_M / MAX_JUMPS_IN_ROW); nothing to turn on")
       for k in ("max_yaw_jump_deg", "max_translation_jump_m", "max_refused_frames")},
    "odometry.source_voxel_m": "the registered points are subsampled at the image resolution",
    "odometry.fixed_threshold_m": "the kernel's scale always follows KISS-ICP's adaptive threshold",
    "place_recognition.xpress.brute_force_max": constant("BRUTE_FORCE_MAX", "place_recognition.database"),
    "place_recognition.xpress.rebuild_fraction": constant("REBUILD_FRACTION", "place_recognition.database"),
    "clutter_filter.n_azimuth": constant("POLAR_AZIMUTHS", "radar.clutter"),
    "clutter_filter.range_bin_px": constant("POLAR_RANGE_BIN_PX", "radar.clutter"),
    "clutter_filter.cell_m": constant("CELL_M", "radar.clutter"),
    "clutter_filter.cell_azimuth_deg": constant("CELL_AZIMUTH_DEG", "radar.clutter"),
    "clutter_filter.train_m": constant("TRAIN_M", "radar.clutter"),
    "clutter_filter.guard_m": constant("GUARD_M", "radar.clutter"),
    "clutter_filter.train_azimuth_deg": constant("TRAIN_AZIMUTH_DEG", "radar.clutter"),
    "clutter_filter.spread_k": constant("SPREAD_K", "radar.clutter"),
    "clutter_filter.hold_db": constant("HOLD_DB", "radar.clutter"),
    "clutter_filter.gap_m": constant("GAP_M", "radar.clutter"),
    "clutter_filter.carry_m": constant("CARRY_M", "radar.clutter"),
    "clutter_filter.rise_db": constant("RISE_DB", "radar.clutter"),
    "clutter_filter.quiet_db": constant("QUIET_DB", "radar.clutter"),
    "clutter_filter.min_intensity": constant("MIN_INTENSITY", "radar.clutter"),
    "clutter_filter.scan_tolerance_m": constant("SCAN_TOLERANCE_M", "datasets.filtered"),
    "clutter_filter.scan_component_share": constant("SCAN_COMPONENT_SHARE", "datasets.filtered"),
    "clutter_filter.scan_max_gap_turns": constant("SCAN_MAX_GAP_TURNS", "datasets.filtered"),
    "clutter_filter.scan_downsample": constant("SCAN_DOWNSAMPLE", "datasets.filtered"),
    "points.range_bin_m": "the image resolution (radar.points.polar_geometry)",
    "points.min_gap_bins": constant("MIN_GAP_BINS", "radar.points"),
    "points.subpixel": constant("SUBPIXEL", "radar.points"),
    "points.cfar_window_bins": constant("CFAR_WINDOW_BINS", "radar.points"),
    "points.cfar_guard_bins": constant("CFAR_GUARD_BINS", "radar.points"),
    "evaluation.segment_step_frames": constant("SEGMENT_STEP_FRAMES", "evaluation.trajectory"),
    "evaluation.segment_fit_half_window_m": constant("SEGMENT_FIT_HALF_WINDOW_M", "evaluation.trajectory"),
    "evaluation.course_window_m": constant("COURSE_WINDOW_M", "evaluation.trajectory"),
    "evaluation.first_align_distance_m": constant("FIRST_ALIGN_DISTANCE_M", "evaluation.trajectory"),
    "multi_session.consistency_distance_scale": constant("CONSISTENCY_DISTANCE_SCALE", "multisession.core"),
    "multi_session.transform_tolerance_per_m": constant("TRANSFORM_TOLERANCE_PER_M", "multisession.core"),
    "multi_session.localize_window_keyframes": constant("LOCALIZE_WINDOW_KEYFRAMES", "multisession.localize"),
    "place_recognition.scan_context": constant("SCAN_CONTEXT", "place_recognition.scan_context"),
    "place_recognition.referee": constant("REFEREE", "place_recognition.referee"),
    "place_recognition.radvlad.n_azimuth": constant("N_AZIMUTH", "place_recognition.radvlad"),
    "place_recognition.radvlad.max_training_rows": constant("MAX_TRAINING_ROWS", "place_recognition.radvlad"),
    "place_recognition.radvlad.kmeans_iterations": constant("KMEANS_ITERATIONS", "place_recognition.radvlad"),
    "place_recognition.radvlad.seed": constant("SEED", "place_recognition.radvlad"),
    "place_recognition.radvlad.vocabulary_stride": constant("VOCABULARY_STRIDE", "place_recognition.radvlad"),
    "place_recognition.xpress.n_azimuth": constant("CURVE_AZIMUTHS", "place_recognition.xpress"),
    "place_recognition.xpress.ellipse_thickness_px": constant("ELLIPSE_THICKNESS_PX", "place_recognition.xpress"),
    "place_recognition.xpress.mask_blind_zone": "always on (xpress_descriptor's blind_radius_px: 0 = no blind zone)",
    **{f"backend.verification.{k}": constant(k.upper(), "backend.verification")
       for k in ("polar_n_azimuth", "polar_n_range", "yaw_hypotheses", "use_odometry_guess",
                 "translation_search_step_px", "translation_search_range_m", "yaw_search_deg", "yaw_search_step_deg",
                 "voxel_size_px", "icp_max_correspondence_px", "icp_fine_correspondence_px", "icp_max_iterations",
                 "icp_max_guesses", "icp_convergence", "inlier_distance_px", "min_constraint_ratio",
                 "ambiguity_margin", "ambiguity_distance_px", "overlap_in_shared_view", "max_rmse_px", "min_points",
                 "max_correction_deg", "max_correction_deg_per_km")},
    **{f"backend.verification.{k}": constant(v, "backend.loop_closure")
       for k, v in (("local_map_frames", "LOCAL_MAP_FRAMES"), ("local_map_align_px", "LOCAL_MAP_ALIGN_PX"),
                    ("local_map_view_px", "LOCAL_MAP_VIEW_PX"), ("max_points", "LOCAL_MAP_MAX_POINTS"),
                    ("consistency_max_gap_frames", "CONFIRM_GAP_FRAMES"),
                    ("consistency_tolerance_px", "CONFIRM_TOLERANCE_PX"))},
    **{f"backend.consistency.{k}": constant(k.upper(), "backend.consistency")
       for k in ("chi2_quantile", "loop_covariance", "loop_sigma_xy_m", "loop_sigma_yaw_deg", "odometry_sigma_xy_m",
                 "odometry_sigma_per_m", "odometry_sigma_deg", "odometry_sigma_deg_per_100m")},
    **{f"backend.pose_graph.{k}": constant(k.upper(), "backend.pose_graph")
       for k in ("prior_sigma_xy_m", "prior_sigma_yaw_deg", "odom_sigma_xy_m", "odom_sigma_xy_per_m",
                 "odom_sigma_yaw_deg", "odom_sigma_yaw_deg_per_m", "loop_sigma_xy_m", "loop_sigma_yaw_deg",
                 "marginals", "max_iterations", "relative_error_tol")},
    "backend.pose_graph.kernel_width": constant("DEFAULT_KERNEL_WIDTH", "backend.pose_graph"),
    "backend.prefetch_frames": constant("PREFETCH_FRAMES", "pipeline"),
    "dataset.pohang": constant("LAYOUT", "datasets.pohang"),
    "dataset.stamp_tolerance_ms": constant("STAMP_TOLERANCE_MS", "datasets.moana"),
    "dataset.stamp_source": constant("STAMP_SOURCE", "datasets.rosbag"),
    "clutter_filter.min_extent_m": constant("MIN_EXTENT_M", "radar.clutter"),
    "points.n_azimuth": constant("N_AZIMUTH", "radar.points"),
    "points.min_echo_bins": constant("MIN_ECHO_BINS", "radar.points"),
    "points.cfar_scale": constant("CFAR_SCALE", "radar.points"),
    "points.min_range_m": "the radar's range annulus: dataset.min_range_m",
    "points.max_range_m": "the radar's range annulus: dataset.max_range_m",
    "points.voxel_size_m": ("gone: the odometry's voxel map and the loop closure's local maps subsample the "
                            "points (odometry.voxel_size_m)"),
    "odometry.map_point_spacing_m": "the image resolution (RadarOdometry._insert)",
    **{f"odometry.{k}": constant(k.upper(), "odometry.priors")
       for k in ("rotation_prior", "rotation_downsample", "rotation_range_weighting", "prior_iterations",
                 "translation_min_response")},
    "place_recognition.radvlad": constant("RADVLAD", "place_recognition.radvlad"),
    "backend.keyframes.every_m": constant("KEYFRAME_EVERY_M", "backend.loop_closure"),
    **{f"place_recognition.xpress.query_shift_{k}": constant("QUERY_SHIFTS", "place_recognition.xpress")
       for k in ("radii_m", "directions", "penalty_per_100m")},
    "multi_session.top_k": "backend.candidates.top_k (one setting for intra- and inter-session queries)",
    "multi_session.min_score": "backend.candidates.min_score (one setting for intra- and inter-session queries)",
    "multi_session.localize_min_loops": "multi_session.min_loops (one setting for joining and relocalising)",
    "evaluation.max_gps_gap_s": constant("MAX_GPS_GAP_S", "evaluation.trajectory"),
    "evaluation.place_recognition.query_stride": constant("QUERY_STRIDE", "place_recognition.experiment"),
    "evaluation.place_recognition.exclude_recent_s": constant("EXCLUDE_RECENT_S", "place_recognition.experiment"),
    "evaluation.loops.wrong_loop_error_m": constant("WRONG_LOOP_ERROR_M", "evaluation.loops"),
    "evaluation.loops.wrong_loop_error_deg": constant("WRONG_LOOP_ERROR_DEG", "evaluation.loops"),
    "experiment": PR_SWEEP_GRID,
    "place_recognition.evaluation.sweep_descriptor_sizes": PR_SWEEP_GRID,
    "place_recognition.evaluation.sweep_cluster_tolerances": PR_SWEEP_GRID,
    "place_recognition.evaluation.sweep_revisit_radii_m": PR_SWEEP_GRID,
    "place_recognition.evaluation.sweep_min_cluster_sizes_px": PR_SWEEP_GRID,
    "place_recognition.evaluation.sweep_binary_thresholds": PR_SWEEP_GRID,
    "place_recognition.evaluation.sweep_clutter_k": PR_SWEEP_GRID,
    "place_recognition.evaluation.sweep_polar_histograms": PR_SWEEP_GRID,
}
"""Keys that are no longer config fields, and where each went (a value no user needs to change is a named
constant beside the code that uses it): a file naming one is an error saying so, with the file and line."""


def _leaf_paths(data: dict[str, Any], prefix: tuple[str, ...] = ()) -> Iterator[tuple[str, ...]]:
    for key, value in data.items():
        path = (*prefix, str(key))
        if isinstance(value, dict) and value:
            yield from _leaf_paths(value, path)
        else:
            yield path


def moved_key_problem(path: tuple[str, ...]) -> str | None:
    """What to say when a file names the key ``path`` that has moved or gone; None when it has not."""
    for n in range(len(path), 0, -1):
        old = ".".join(path[:n])
        if old in REMOVED_KEYS:
            return f"{'.'.join(path)} was removed from the config: it is now {REMOVED_KEYS[old]}"
        if old in MOVED_KEYS:
            new = ".".join([MOVED_KEYS[old], *path[n:]])
            return f"{'.'.join(path)} has moved: write it as {new} (docs/configuration.md)"
    return None


def check_moved_keys(data: dict[str, Any], source: YamlMapping | None = None) -> None:
    """ConfigError (naming the file and line of ``source``, if given) when ``data`` names a moved or removed key."""
    for path in _leaf_paths(data):
        problem = moved_key_problem(path)
        if problem is not None:
            raise ConfigError(problem, source.path if source else None, source.line(path) if source else None)


def _format_validation_error(err: ValidationError) -> str:
    parts = []
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"])
        parts.append(f"{loc}: {e['msg']}")
    return "; ".join(parts)


def load_config(path: str | Path | None = None, overrides: dict[str, Any] | None = None) -> XpressSlamConfig:
    """Defaults, then the YAML file at ``path`` (if any), then ``overrides`` (a nested dict)."""
    source = read_yaml_mapping(path) if path is not None else None
    data = source.data if source is not None else {}
    check_moved_keys(data, source)
    if overrides:
        check_moved_keys(overrides)
        data = deep_merge(data, overrides)
    try:
        return XpressSlamConfig.model_validate(data)
    except ValidationError as err:
        line = source.line(err.errors()[0]["loc"]) if source is not None and err.errors() else None
        raise ConfigError(f"invalid config: {_format_validation_error(err)}", path, line) from None


COMMENT_COLUMN = 40
"""dump-config aligns the comments of a section's fields after its widest ``key: value`` of at most this width."""


def _section_lines(model: BaseModel, indent: int, comments: bool) -> list[str]:
    pad = " " * indent
    data = model.model_dump(mode="json")
    out: list[str] = []
    leaves: list[tuple[str, str]] = []

    def flush() -> None:
        width = max((len(text) for text, _ in leaves if len(text) <= COMMENT_COLUMN), default=0)
        out.extend(f"{text:<{width}}  # {note}" if comments and note else text for text, note in leaves)
        leaves.clear()

    for name, info in type(model).model_fields.items():
        value = getattr(model, name)
        note = info.description or ""
        if isinstance(value, BaseModel):
            flush()
            if indent == 0 and out:
                out.append("")
            if comments and note and indent == 0:
                out.append(f"# {note}")
            out.append(f"{pad}{name}:" + (f"  # {note}" if comments and note and indent else ""))
            out.extend(_section_lines(value, indent + 2, comments))
        else:
            text = yaml.safe_dump(data[name], default_flow_style=True, width=10 ** 6).removesuffix("\n...\n")
            leaves.append((f"{pad}{name}: {text.strip()}", note))
    flush()
    return out


def config_to_yaml(config: BaseModel, comments: bool = True) -> str:
    """The config as YAML text, every field written out, each with its description as a comment."""
    return "\n".join(_section_lines(config, 0, comments)) + "\n"


def save_config(config: Section, path: str | Path) -> Path:
    path = Path(path)
    path.write_text(config_to_yaml(config))
    return path
