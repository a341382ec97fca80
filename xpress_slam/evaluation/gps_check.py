"""GPS fixes checked before they judge: no-fix rows, repeated stamps and fixes their neighbours contradict. Pure.

A reference that believes one fix 5 km off, or a receiver's ``0, 0`` no-fix rows, turns an ATE of metres into
kilometres and drags every aligned file with it. So the fixes are screened where GPS becomes the reference
(``evaluation.trajectory.gps_at_stamps``), and each rejected fix is named with its reason.

Two fixes agree when the distance between them is at most ``MAX_SHIP_SPEED_M_S`` times their time apart plus
``FIX_JUMP_ALLOWANCE_M`` (what the two fixes' own errors may add). Each fix is compared with up to
``NEIGHBOURS`` accepted fixes either side in time; fixes that disagree with most of their neighbours are
dropped, then the worst one at a time, until every accepted fix agrees with its neighbours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geodesy import LocalFrame
from ..types import GpsTrack

MAX_SHIP_SPEED_M_S = 30.0
"""No ship exceeds about 30 m/s (58 kn: fast ferries and patrol craft); a fix implying more is wrong."""
FIX_JUMP_ALLOWANCE_M = 50.0
"""The distance two fixes' own errors may add to the ship's travel between them: a few metres each in
open sky, some tens with multipath near quays; 50 m stays far below the kilometres of a wrong fix."""
NEIGHBOURS = 3
"""Accepted fixes on each side in time that a fix is compared with."""


@dataclass(frozen=True)
class RejectedFix:
    """One GPS fix left out of the reference, and why."""

    index: int
    """Row of the fix in the ``GpsTrack`` (time order)."""
    stamp_ns: int
    reason: str
    source: str | None = None
    """The file the fix was read from, when known."""
    line: int | None = None
    """Its line in that file, when known."""

    @property
    def where(self) -> str:
        """``file:line`` (or the stamp, where the file or line is not known)."""
        at = f"stamp {self.stamp_ns * 1e-9:.3f} s"
        if self.source is None:
            return at
        return f"{self.source}:{self.line}" if self.line is not None else f"{self.source} ({at})"

    def to_dict(self) -> dict[str, object]:
        return {"file": self.source, "line": self.line, "stamp_ns": int(self.stamp_ns), "reason": self.reason}


def is_no_fix(lat_deg: np.ndarray, lon_deg: np.ndarray) -> np.ndarray:
    """Rows that are not a position: not finite, or exactly 0, 0 (what receivers write without a fix)."""
    lat, lon = np.asarray(lat_deg, float), np.asarray(lon_deg, float)
    return ~(np.isfinite(lat) & np.isfinite(lon)) | ((lat == 0.0) & (lon == 0.0))


def duplicate_stamps(stamps_ns: np.ndarray) -> np.ndarray:
    """Rows whose stamp an earlier row already has (the earlier row is kept)."""
    t = np.asarray(stamps_ns, np.int64)
    _, first = np.unique(t, return_index=True)
    out = np.ones(len(t), bool)
    out[first] = False
    return out


def _disagreements(t_s: np.ndarray, xy: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """Per fix: how many of its ``NEIGHBOURS`` kept neighbours on each side (among ``kept``) it disagrees with;
    0 for fixes not kept."""
    idx = np.flatnonzero(kept)
    count = np.zeros(len(t_s), int)
    for k in range(1, NEIGHBOURS + 1):
        a, b = idx[:-k], idx[k:]
        if not len(a):
            break
        bad = np.hypot(*(xy[b] - xy[a]).T) > MAX_SHIP_SPEED_M_S * (t_s[b] - t_s[a]) + FIX_JUMP_ALLOWANCE_M
        np.add.at(count, a[bad], 1)
        np.add.at(count, b[bad], 1)
    return count


def implausible_fixes(stamps_ns: np.ndarray, xy_m: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """Among the ``kept`` fixes (sorted, distinct stamps), those their neighbours contradict
    (``MAX_SHIP_SPEED_M_S``, ``FIX_JUMP_ALLOWANCE_M``): the mask of the fixes to reject."""
    t = np.asarray(stamps_ns, np.int64)
    t_s = (t - t[0]) * 1e-9 if len(t) else np.zeros(0)
    xy = np.asarray(xy_m, float)
    start = np.asarray(kept, bool)
    kept = start.copy()
    while kept.sum() > 2:
        count = _disagreements(t_s, xy, kept)
        if not count.any():
            break
        most = count > NEIGHBOURS  # disagrees with most of its neighbours
        if most.any():
            kept[most] = False
        else:
            kept[int(np.argmax(count))] = False
    return start & ~kept


def jump_reason(stamps_ns: np.ndarray, xy_m: np.ndarray, kept: np.ndarray, i: int) -> str:
    """Why fix ``i`` was rejected: its distance to the nearest accepted fix in time and the speed that implies."""
    idx = np.flatnonzero(kept)
    if not len(idx):
        return "no accepted fix near it"
    j = int(idx[np.argmin(np.abs(np.asarray(stamps_ns, np.int64)[idx] - int(stamps_ns[i])))])
    d = float(np.hypot(*(np.asarray(xy_m, float)[i] - np.asarray(xy_m, float)[j])))
    dt = abs(int(stamps_ns[i]) - int(stamps_ns[j])) * 1e-9
    speed = f", {d / dt:.0f} m/s" if dt > 0 else ""
    return (f"{d:.0f} m from the fix {dt:.1f} s away{speed}: inconsistent with its neighbours "
            f"(a ship stays below {MAX_SHIP_SPEED_M_S:g} m/s; fixes may differ by {FIX_JUMP_ALLOWANCE_M:g} m more)")


@dataclass
class CheckedFixes:
    """The fixes of a ``GpsTrack`` that may judge, in local metres, and those rejected."""

    stamps_ns: np.ndarray
    """Accepted fixes' stamps, ascending."""
    xy_m: np.ndarray
    """(N, 2) accepted fixes, east/north metres about the origin."""
    rejected: list[RejectedFix]
    n_fixes: int
    """Fixes in the track, rejected ones included."""
    origin: tuple[float, float]

    def summary(self, shown: int = 5) -> str:
        """One line: how many fixes were rejected, the first ``shown`` named with their reasons."""
        named = "; ".join(f"{r.where}: {r.reason}" for r in self.rejected[:shown])
        more = f"; and {len(self.rejected) - shown} more (metrics.json)" if len(self.rejected) > shown else ""
        return f"{len(self.rejected)} of {self.n_fixes} GPS fixes rejected as implausible: {named}{more}"


def first_position(gps: GpsTrack) -> tuple[float, float]:
    """(lat, lon) of the earliest fix that is a position (not 0, 0 or NaN)."""
    ok = np.flatnonzero(~is_no_fix(gps.lat_deg, gps.lon_deg))
    if not len(ok):
        raise ValueError("no GPS fix is a position (all are 0, 0 or not numbers)")
    k = int(ok[np.argmin(gps.stamps_ns[ok])])
    return float(gps.lat_deg[k]), float(gps.lon_deg[k])


def check_fixes(gps: GpsTrack, origin: tuple[float, float] | None = None) -> CheckedFixes:
    """The fixes of ``gps`` in local metres about ``origin`` (None: the first position), without the no-fix
    rows, repeated stamps and fixes their neighbours contradict; each of those named in ``rejected``."""
    order = np.argsort(gps.stamps_ns, kind="stable")
    t, lat, lon = gps.stamps_ns[order], gps.lat_deg[order], gps.lon_deg[order]
    origin = first_position(gps) if origin is None else (float(origin[0]), float(origin[1]))
    no_fix, repeated = is_no_fix(lat, lon), duplicate_stamps(t)
    xy = np.full((len(t), 2), np.nan)
    good = ~(no_fix | repeated)
    if good.any():
        xy[good] = LocalFrame(*origin).to_local(lat[good], lon[good])
    jumped = implausible_fixes(t, xy, good)
    kept = good & ~jumped
    reasons = {}
    for i in np.flatnonzero(~kept):
        reasons[int(i)] = ("no fix (latitude and longitude 0, 0 or not numbers)" if no_fix[i] else
                           "repeats the stamp of an earlier fix" if repeated[i] else jump_reason(t, xy, kept, int(i)))
    lines = getattr(gps, "lines", None)
    source = getattr(gps, "source", None)
    rejected = [RejectedFix(int(order[i]), int(t[i]), why, source,
                            None if lines is None else int(lines[order[i]])) for i, why in reasons.items()]
    return CheckedFixes(t[kept], xy[kept], rejected, len(t), origin)
