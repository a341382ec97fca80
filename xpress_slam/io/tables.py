"""Values and tables as files and people read them: one cell format for every human-readable table
(the terminal, Markdown, report.html), one for CSV, and one writer of a table as Markdown, CSV and JSON."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .run_folder import write_atomically

NOT_AVAILABLE = "n/a"


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return None if not math.isfinite(float(value)) else float(value)
    if isinstance(value, Path):
        return str(value)
    return value


def write_json(path: str | Path, data: dict[str, Any]) -> Path:
    """JSON with NaN/inf as null and numpy values as plain numbers."""
    return write_atomically(path, json.dumps(_jsonable(data), indent=2) + "\n")


def counted(n: int, noun: str, plural: str | None = None) -> str:
    """``1 keyframe``, ``3 keyframes``, ``2 revisit stretches``: a count with its noun in the right number."""
    return f"{n} {noun if n == 1 else plural or noun + 's'}"


def fmt(value: Any, digits: int = 2) -> str:
    """A value for a table cell: ``n/a`` when it is undefined (None, NaN, inf), never 0.00.

    Numbers get ``digits`` decimals (one more where that would show a non-zero as zero), integers and
    strings stay as they are, booleans read yes / no, mappings ``key=value, ...`` and sequences
    ``a, b`` (``-`` when empty).
    """
    if value is None:
        return NOT_AVAILABLE
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(value)
    if isinstance(value, dict):
        return ", ".join(f"{k}={fmt(v, digits)}" for k, v in value.items())
    if isinstance(value, (list, tuple)):
        return ", ".join(fmt(v, digits) for v in value) if value else "-"
    if isinstance(value, float) or hasattr(value, "__float__"):
        try:
            v = float(value)
        except (TypeError, ValueError):
            return str(value)
        if not math.isfinite(v):
            return NOT_AVAILABLE
        return f"{v:.{digits}f}" if v == 0 or abs(v) >= 10.0 ** -digits else f"{v:.{digits + 1}f}"
    return str(value)


def csv_cell(value: Any) -> Any:
    """A value for a CSV cell: floats to 6 significant digits, empty when undefined (NaN, inf)."""
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.6g}" if np.isfinite(value) else ""
    return value


def markdown_table(rows: Sequence[dict], columns: Sequence[tuple[str, str]]) -> str:
    """A GitHub Markdown table of the given (key, header) columns, cells by ``fmt``."""
    def cell(value: Any) -> str:
        return fmt(value).replace("|", "/")

    head = "| " + " | ".join(h for _, h in columns) + " |"
    sep = "|" + "|".join("---" for _ in columns) + "|"
    body = ["| " + " | ".join(cell(r.get(k, "")) for k, _ in columns) + " |" for r in rows]
    return "\n".join([head, sep, *body]) + "\n"


def write_table(path_stem: str | Path, rows: Sequence[dict], columns: Sequence[tuple[str, str]] | None = None,
                title: str | None = None) -> dict[str, Path]:
    """Rows of flat dicts as ``<stem>.md`` (the ``columns``, (key, header) pairs, or else every field),
    ``<stem>.csv`` (every field, cells by ``csv_cell``) and ``<stem>.json`` (the rows as they are)."""
    stem = Path(path_stem)
    fields: list[str] = []
    for r in rows:
        fields += [k for k in r if k not in fields]
    if not fields and columns:
        fields = [k for k, _ in columns]
    md_path = stem.parent / f"{stem.name}.md"
    md_path.write_text((f"# {title}\n\n" if title else "") + markdown_table(rows, columns or [(f, f) for f in fields]))
    csv_path = stem.parent / f"{stem.name}.csv"
    with csv_path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: csv_cell(r.get(k, "")) for k in fields})
    json_path = write_json(stem.parent / f"{stem.name}.json", {"rows": list(rows)})
    return {"md": md_path, "csv": csv_path, "json": json_path}
