"""Parameter sweeps: a grid of config values by dotted path, its settings, and the per-setting table.

A grid file (YAML) names config fields by their dotted paths and lists the values to try::

    grid:
      backend.pose_graph.robust_kernel: [cauchy, huber]
      place_recognition.xpress.descriptor_size: [10, 20, 100]

Its settings are the cross product of the lists (in file order, the last key varying fastest). Each
setting is a nested override dict for ``load_config``. ``setting_table`` turns the rows of every
(setting, sequence) run into one row per setting: the mean of the headline metrics over the
sequences that ran, and the loop-closed ATE per sequence. No file writing here.
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from .config import XpressSlamConfig, moved_key_problem, load_config
from .config_base import read_yaml_mapping
from .errors import ConfigError

HEADLINE_METRICS = ("ate_loop_closed_m", "ate_odometry_m", "ate_reduction_pct", "drift_loop_closed_pct",
                    "loops_accepted", "wrong_loops", "loop_recall_pct", "fps")
"""The summary-row columns averaged over the sequences of a setting."""

PER_SEQUENCE_METRIC = "ate_loop_closed_m"
"""The metric also given per sequence in the per-setting table."""


@dataclass(frozen=True)
class Setting:
    """One point of the grid: its values by dotted path, a readable label and a folder-safe id."""

    index: int
    values: dict[str, Any]
    label: str

    @property
    def folder(self) -> str:
        safe = re.sub(r"[^A-Za-z0-9_.=-]+", "_", self.label.replace(", ", "__"))
        return f"{self.index:03d}_{safe}"[:120]

    def overrides(self) -> dict[str, Any]:
        """The nested dict that ``load_config`` merges over the base config."""
        out: dict[str, Any] = {}
        for path, value in self.values.items():
            node = out
            *parents, leaf = path.split(".")
            for p in parents:
                node = node.setdefault(p, {})
            node[leaf] = value
        return out


@dataclass(frozen=True)
class SweepGrid:
    """The parsed grid file: an ordered mapping of dotted path -> values."""

    path: Path
    parameters: dict[str, list[Any]]

    def settings(self) -> list[Setting]:
        keys = list(self.parameters)
        short = _short_names(keys)
        out = []
        for k, combo in enumerate(itertools.product(*(self.parameters[p] for p in keys))):
            values = dict(zip(keys, combo))
            label = ", ".join(f"{short[p]}={v}" for p, v in values.items())
            out.append(Setting(k, values, label))
        return out


def _short_names(paths: list[str]) -> dict[str, str]:
    """The last part of each dotted path, longer where two would read the same."""
    out = {}
    for p in paths:
        parts = p.split(".")
        for n in range(1, len(parts) + 1):
            name = ".".join(parts[-n:])
            if sum(q.split(".")[-n:] == parts[-n:] for q in paths) == 1:
                break
        out[p] = name
    return out


def _field_problem(model: type[BaseModel], path: str) -> str | None:
    """None when ``path`` names a single field of the config; else what is wrong with it."""
    node: Any = model
    parts = path.split(".")
    for k, part in enumerate(parts):
        fields = getattr(node, "model_fields", None)
        if fields is None or part not in fields:
            return f"{path!r} is not a config field (unknown {'.'.join(parts[: k + 1])!r}; see xpress-slam dump-config)"
        node = fields[part].annotation
    if isinstance(node, type) and issubclass(node, BaseModel):
        return f"{path!r} is a config section: name one of its fields"
    return None


def load_grid(path: str | Path) -> SweepGrid:
    """Read and check a grid file: every key a config field, every value list non-empty and valid."""
    source = read_yaml_mapping(path, expected="a mapping with a 'grid:' section")
    path, data = source.path, source.data
    if not isinstance(data.get("grid"), dict) or not data["grid"]:
        raise ConfigError("a grid file needs a 'grid:' mapping of config fields (dotted paths) to lists of values",
                          path)
    unknown = set(data) - {"grid", "description"}
    if unknown:
        raise ConfigError(f"unknown top-level key(s) {', '.join(sorted(unknown))} (known: grid, description)", path)
    params: dict[str, list[Any]] = {}
    for key, values in data["grid"].items():
        key = str(key)
        line = source.line(("grid", key))
        problem = moved_key_problem(tuple(key.split("."))) or _field_problem(XpressSlamConfig, key)
        if problem is not None:
            raise ConfigError(problem, path, line)
        values = values if isinstance(values, list) else [values]
        if not values:
            raise ConfigError(f"{key!r} has no values", path, line)
        for v in values:
            single = Setting(0, {key: v}, "")
            try:
                load_config(None, single.overrides())
            except ConfigError as exc:
                raise ConfigError(f"{key}={v!r} is not a valid value ({str(exc).split(': ', 1)[-1]})", path, line) \
                    from None
        params[key] = values
    return SweepGrid(path, params)


def _mean(values: list[Any]) -> float | None:
    vals = [float(v) for v in values if isinstance(v, (int, float)) and v is not None and math.isfinite(float(v))]
    return sum(vals) / len(vals) if vals else None


def setting_table(settings: list[Setting], sequences: list[str], rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per setting: its values, how many sequences ran / failed, the mean headline metrics
    and ``PER_SEQUENCE_METRIC`` per sequence. ``rows`` are the (setting, sequence) rows with a
    'setting' label column and a 'status' column."""
    out = []
    for s in settings:
        mine = [r for r in rows if r.get("setting") == s.label]
        ok = [r for r in mine if r.get("status") == "ok"]
        row: dict[str, Any] = {"setting": s.label, **s.values, "sequences_ok": len(ok),
                               "sequences_failed": len(mine) - len(ok)}
        for m in HEADLINE_METRICS:
            row[f"mean_{m}"] = _mean([r.get(m) for r in ok])
        by_seq = {r["sequence"]: r for r in ok}
        for name in sequences:
            row[f"{PER_SEQUENCE_METRIC}[{name}]"] = by_seq.get(name, {}).get(PER_SEQUENCE_METRIC)
        out.append(row)
    return out
