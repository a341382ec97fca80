"""The config a user reads: a description on every field, dump-config's comments, moved keys, line numbers."""

from __future__ import annotations

import pytest
import yaml
from pydantic import BaseModel

from xpress_slam.cli.app import main
from xpress_slam.config import MOVED_KEYS, XpressSlamConfig, config_to_yaml, load_config
from xpress_slam.config_base import read_yaml_mapping
from xpress_slam.errors import ConfigError, DataError
from xpress_slam.sweep import load_grid


def _fields(model: type[BaseModel], prefix: str = ""):
    for name, info in model.model_fields.items():
        yield prefix + name, info
        if isinstance(info.annotation, type) and issubclass(info.annotation, BaseModel):
            yield from _fields(info.annotation, f"{prefix}{name}.")


def test_every_field_of_the_config_has_a_one_line_description():
    fields = dict(_fields(XpressSlamConfig))
    assert {"backend.verification.min_inlier_ratio", "place_recognition.xpress.descriptor_size",
            "evaluation.place_recognition.revisit_radius_m"} <= set(fields)  # every section's fields are walked
    missing = [path for path, info in fields.items() if not (info.description or "").strip()]
    assert missing == []
    long = [path for path, info in fields.items() if len(info.description) > 80 or "\n" in info.description]
    assert long == []


def test_a_user_has_at_most_80_settings_to_hold_in_mind():
    """Outside the simulator's config (its own section of a scenario file); the rest are named constants."""
    leaves = [path for path, info in _fields(XpressSlamConfig)
              if not (isinstance(info.annotation, type) and issubclass(info.annotation, BaseModel))]
    assert 60 < len(leaves) <= 80, len(leaves)


def test_dump_config_comments_every_key_and_reads_back_as_the_defaults(tmp_path, capsys):
    assert main(["dump-config"]) == 0
    text = capsys.readouterr().out
    assert text == config_to_yaml(XpressSlamConfig())
    keys = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    assert len(keys) == len(dict(_fields(XpressSlamConfig)))
    assert [line for line in keys if "  # " not in line and not line.endswith(":")] == []  # a leaf: key: value  # why
    described = {line.split(":")[0].strip(): line.split("  # ", 1)[1] for line in keys if "  # " in line}
    assert described["top_k"] == "Matches verified per keyframe query (and other session)."
    assert "# Keyframes, loop closure and the pose graph." in text.splitlines()  # a section's comment above it
    assert XpressSlamConfig.model_validate(yaml.safe_load(text)) == XpressSlamConfig()
    dumped = tmp_path / "dumped.yaml"
    dumped.write_text(text)
    assert load_config(dumped) == XpressSlamConfig()


def test_dump_config_reads_back_an_overridden_config(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("backend:\n  pose_graph:\n    robust_kernel: huber\nevaluation:\n  segment_lengths_m: [100, 300]\n"
                    "place_recognition:\n  method: ringkey\n")
    cfg = load_config(path)
    again = tmp_path / "again.yaml"
    again.write_text(config_to_yaml(cfg))
    assert load_config(again) == cfg
    assert cfg.backend.pose_graph.robust_kernel == "huber" and cfg.evaluation.segment_lengths_m == [100.0, 300.0]


@pytest.mark.parametrize("old, new", [
    ("place_recognition.evaluation.revisit_radius_m", "evaluation.place_recognition.revisit_radius_m"),
])
def test_a_user_file_naming_a_moved_key_gets_one_error_with_the_new_key_and_the_line(tmp_path, old, new):
    *sections, leaf = old.split(".")
    text = "odometry:\n  deskew: true\n"
    for depth, name in enumerate(sections):
        text += "  " * depth + f"{name}:\n"
    text += "  " * len(sections) + f"{leaf}: [1]\n"
    path = tmp_path / "old.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(err.value).startswith(f"{path}:{3 + len(sections)}: {old} has moved: write it as {new}")
    with pytest.raises(ConfigError, match=f"write it as {new}"):  # a nested override dict too, without a file
        load_config(None, yaml.safe_load(text))
    # and written where it now lives, the value is taken
    *new_sections, new_leaf = new.split(".")
    moved = {new_leaf: 1.0}
    for name in reversed(new_sections):
        moved = {name: moved}
    cfg = load_config(None, moved)
    node = cfg
    for name in new.split("."):
        node = getattr(node, name)
    assert node == 1.0


def test_every_moved_key_names_a_field_that_exists():
    fields = dict(_fields(XpressSlamConfig))
    assert all(new in fields for new in MOVED_KEYS.values())


def test_every_removed_key_is_gone_and_its_constant_exists():
    """A removed setting is no field any more, and the constant its message names is there, documented."""
    import importlib
    import re

    from xpress_slam.config import REMOVED_KEYS

    fields = dict(_fields(XpressSlamConfig))
    for key, where in REMOVED_KEYS.items():
        assert key not in fields and not any(f.startswith(key + ".") for f in fields), key
        m = re.fullmatch(r"the constant (\w+) in (xpress_slam[\w.]+)", where)
        if m is not None:
            module = importlib.import_module(m.group(2))
            assert hasattr(module, m.group(1)), where


def test_a_removed_benchmark_knob_says_where_it_went(tmp_path):
    path = tmp_path / "old.yaml"
    path.write_text("place_recognition:\n  xpress:\n    brute_force_max: 0\n")
    with pytest.raises(ConfigError, match=r"old.yaml:3: place_recognition.xpress.brute_force_max was removed from the "
                                          r"config: it is now the constant BRUTE_FORCE_MAX in "
                                          r"xpress_slam.place_recognition.database"):
        load_config(path)


def test_a_sweep_grid_naming_a_moved_key_gets_the_new_key_and_its_line(tmp_path):
    path = tmp_path / "grid.yaml"
    path.write_text("grid:\n  backend.pose_graph.robust_kernel: [cauchy]\n"
                    "  place_recognition.evaluation.revisit_radius_m: [50, 100]\n")
    with pytest.raises(ConfigError, match=r"grid.yaml:3: .* write it as evaluation.place_recognition.revisit_radius_m"):
        load_grid(path)
    path.write_text("grid:\n  evaluation.place_recognition.revisit_radius_m: [50, 100]\n")
    assert load_grid(path).parameters == {"evaluation.place_recognition.revisit_radius_m": [50, 100]}


def test_an_invalid_value_names_the_file_and_line(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("odometry:\n  deskew: true\nbackend:\n  keyframes:\n    every_frames: 0\n")
    with pytest.raises(ConfigError, match=r"c.yaml:5: invalid config: backend.keyframes.every_frames"):
        load_config(path)
    path.write_text("backend:\n  nonsense: 1\n")
    with pytest.raises(ConfigError, match=r"c.yaml:2: invalid config: backend.nonsense"):
        load_config(path)


def test_the_yaml_reader_gives_each_keys_line_and_errors_with_the_line(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text("# a comment\na:\n  b: 1\n  c:\n    d: [1, 2]\ne: x\n")
    doc = read_yaml_mapping(path)
    assert doc.data == {"a": {"b": 1, "c": {"d": [1, 2]}}, "e": "x"}
    assert doc.lines == {("a",): 2, ("a", "b"): 3, ("a", "c"): 4, ("a", "c", "d"): 5, ("e",): 6}
    assert doc.line(("a", "c", "d", 0)) == 5 and doc.line(("a", "zz")) == 2 and doc.line(("zz",)) is None
    path.write_text("a:\n  b: [1, 2\n")
    with pytest.raises(ConfigError, match=r"m.yaml:3: not valid YAML"):
        read_yaml_mapping(path)
    path.write_text("- 1\n- 2\n")
    with pytest.raises(DataError, match=r"m.yaml: the top level must be a mapping of names"):
        read_yaml_mapping(path, DataError, "a mapping of names")
    path.write_text("")
    assert read_yaml_mapping(path).data == {}
    with pytest.raises(ConfigError, match="nope.yaml: file not found"):
        read_yaml_mapping(tmp_path / "nope.yaml")


def test_every_shipped_config_file_loads_as_what_it_is():
    """configs/*.yaml: SLAM configs, sweep grids, the pr-eval ablation grid and simulator overrides, each read
    by its own reader (an unknown or removed key would be an error)."""
    from pathlib import Path

    from xpress_slam.config_base import read_yaml_mapping
    from xpress_slam.runs.pr_evaluation import load_pr_sweep
    from xpress_slam.simulation import get_scenario

    kinds = {}
    for path in sorted((Path(__file__).resolve().parents[1] / "configs").glob("*.yaml")):
        if path.name.endswith("_grid.yaml"):
            assert load_grid(path).settings()
            kinds[path.name] = "sweep grid"
        elif path.name == "pr_sensitivity.yaml":
            assert load_pr_sweep(path).binary_thresholds
            kinds[path.name] = "pr-eval grid"
        elif path.name.startswith("simulation_") or path.name == "weather_storm_ss4.yaml":
            get_scenario("small_loop", read_yaml_mapping(path).data)
            kinds[path.name] = "simulation"
        else:
            load_config(path)
            kinds[path.name] = "config"
    assert list(kinds.values()).count("config") >= 5 and "pr-eval grid" in kinds.values()
