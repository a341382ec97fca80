"""The base of every config section (pydantic), and the one reader of YAML files with line numbers.

Every field of a section has a one-line ``description`` (``xpress-slam dump-config`` prints it as a
comment); a longer explanation, where one helps, stays in the field's docstring.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict

from .errors import ConfigError, XpressSlamError


class Section(BaseModel):
    """A config section. YAML files override only the fields they name; the rest keep defaults."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)


def deep_merge(base: dict[str, Any], override: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``override`` laid over it, nested dicts merged key by key (neither is changed)."""
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


@dataclass(frozen=True)
class YamlMapping:
    """A YAML file whose top level is a mapping: its data and the line of every key."""

    path: Path
    data: dict[str, Any]
    lines: dict[tuple[str, ...], int] = field(default_factory=dict)
    """Line (1-based) of each key, by its path of keys from the top (``("backend", "enabled")``)."""

    def line(self, keys: tuple[Any, ...]) -> int | None:
        """The line of the deepest of ``keys`` (a path into the data) that the file names, or None."""
        keys = tuple(str(k) for k in keys)
        for n in range(len(keys), 0, -1):
            if keys[:n] in self.lines:
                return self.lines[keys[:n]]
        return None


def _key_lines(node: yaml.Node, prefix: tuple[str, ...], out: dict[tuple[str, ...], int],
               repeated: list[tuple[tuple[str, ...], int, int]]) -> None:
    """The line of every key path into ``out``; a key given twice in one mapping into ``repeated``."""
    if isinstance(node, yaml.MappingNode):
        seen: dict[str, int] = {}
        for key, value in node.value:
            path = (*prefix, str(key.value))
            line = key.start_mark.line + 1
            if str(key.value) in seen:
                repeated.append((path, seen[str(key.value)], line))
            seen[str(key.value)] = line
            out.setdefault(path, line)
            _key_lines(value, path, out, repeated)


TEXT_BOMS = ((b"\xef\xbb\xbf", "utf-8-sig"), (b"\xff\xfe\x00\x00", "utf-32"), (b"\x00\x00\xfe\xff", "utf-32"),
             (b"\xff\xfe", "utf-16"), (b"\xfe\xff", "utf-16"))
"""Byte-order marks and the encodings they announce (a UTF-16 file saved by a Windows editor has one)."""


def read_text(path: str | Path, error: type[XpressSlamError] = ConfigError) -> str:
    """A text file (config, side file, table): UTF-8, or UTF-16/32 announced by a byte-order mark; ``error``
    naming the file and line when it is neither, never a traceback or silently replaced characters."""
    path = Path(path)
    data = path.read_bytes()
    encoding = next((enc for bom, enc in TEXT_BOMS if data.startswith(bom)), "utf-8")
    try:
        text = data.decode(encoding)
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1 if encoding == "utf-8" else None
        raise error(f"not {encoding.upper()} text (byte 0x{data[exc.start]:02x} at offset {exc.start}); save it "
                    "as UTF-8", path, line) from None
    return text.lstrip("\ufeff")


def read_yaml_mapping(path: str | Path, error: type[XpressSlamError] = ConfigError,
                      expected: str = "a mapping of section names") -> YamlMapping:
    """Read a YAML file whose top level is a mapping (an empty file is an empty one); ``error`` naming
    the file and line when it is missing, not YAML, or not a mapping (``expected`` says of what)."""
    path = Path(path)
    if not path.is_file():
        raise error("file not found", path)
    text = read_text(path, error)
    try:
        data = yaml.safe_load(text)
        root = yaml.compose(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise error(f"not valid YAML ({getattr(exc, 'problem', None) or exc})", path,
                    mark.line + 1 if mark is not None else None) from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise error(f"the top level must be {expected}", path)
    lines: dict[tuple[str, ...], int] = {}
    repeated: list[tuple[tuple[str, ...], int, int]] = []
    if root is not None:
        _key_lines(root, (), lines, repeated)
    if repeated:  # YAML keeps the last silently: one of the two is a mistake
        keys, first, again = repeated[0]
        raise error(f"'{'.'.join(keys)}' is given twice (lines {first} and {again}); keep one", path, again)
    return YamlMapping(path, data, lines)
