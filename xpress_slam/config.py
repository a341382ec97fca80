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
from .place_recognition.config import PlaceRecognitionConfig, PrSweepConfig
from .radar.config import ClutterFilterConfig, PointsConfig


class ExperimentConfig(Section):
    """Knobs of the experiment commands, not of a SLAM run."""

    pr_sweep: PrSweepConfig = Field(default_factory=PrSweepConfig,
                                    description="pr-eval --sweep: the XPRESS ablation grid (paper Table III).")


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
    experiment: ExperimentConfig = Field(default_factory=ExperimentConfig,
                                         description="Experiment knobs (pr-eval --sweep), not used by SLAM.")


MOVED_KEYS = {
    "place_recognition.evaluation": "evaluation.place_recognition",
    "points.invert_intensity": "dataset.inverted",
    **{f"place_recognition.evaluation.sweep_{name}": f"experiment.pr_sweep.{name}"
       for name in PrSweepConfig.model_fields},
}
"""Keys that have moved (by dotted path, a section moves with its fields): a file naming the old one is an error
naming the new one."""
REMOVED_KEYS = {
    **{f"odometry.{k}": ("the odometry estimates each turn's motion during the antenna's turn from its points; "
                        "there is no separate deskew stage to set (docs/odometry.md)")
       for k in ("deskew_iterations", "deskew_lag_frames", "deskew_prior")},
    **{f"odometry.{k}": ("every turn is judged before it is believed (odometry/turn_judge.py, "
                        "MAX_YAW_JUMP_DEG / MAX_TRANSLATION_JUMP_M / MAX_JUMPS_IN_ROW); nothing to turn on")
       for k in ("max_yaw_jump_deg", "max_translation_jump_m", "max_refused_frames")},
    "odometry.source_voxel_m": "the registered points are subsampled at the image resolution",
    "odometry.fixed_threshold_m": "the kernel's scale always follows KISS-ICP's adaptive threshold",
    "place_recognition.xpress.brute_force_max": "a benchmark knob, now BRUTE_FORCE_MAX in place_recognition.database",
    "place_recognition.xpress.rebuild_fraction": "a benchmark knob, now REBUILD_FRACTION in place_recognition.database",
}
"""Keys that are no longer config fields, and where the setting went."""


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
            return f"{'.'.join(path)} is no longer a config field ({REMOVED_KEYS[old]})"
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
