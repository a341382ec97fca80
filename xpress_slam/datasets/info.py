"""A summary of a sequence (``SequenceInfo``): frames, timing, image, GPS coverage and gaps. Pure: no I/O.

GPS coverage is the fraction of frames that GPS fixes bracket with no gap longer than the gap
threshold (so a position can be interpolated for them); frames before the first or after the last
fix are not covered. The default gap threshold is the larger of 2 s and three median GPS intervals.
"""

from __future__ import annotations

from datetime import datetime, timezone
from typing import Any

import numpy as np

from ..types import GpsTrack, Sequence, SequenceInfo

MAX_LISTED_GAPS = 5
FRAME_GAP_FACTOR = 1.5
"""Two frames further apart than this many median frame intervals have a gap between them (a turn or more
missing)."""


def frame_gaps(stamps_ns: np.ndarray) -> np.ndarray:
    """Indices k of the frames followed by a gap (``stamps[k + 1] - stamps[k]`` over ``FRAME_GAP_FACTOR`` median
    intervals)."""
    dt = np.diff(np.asarray(stamps_ns, np.int64))
    return np.flatnonzero(dt > FRAME_GAP_FACTOR * np.median(dt)) if len(dt) else np.zeros(0, np.int64)


def _iso(stamp_ns: int) -> str:
    return datetime.fromtimestamp(stamp_ns * 1e-9, tz=timezone.utc).isoformat(timespec="milliseconds")


def gps_gaps(frame_stamps_ns: np.ndarray, gps: GpsTrack | None,
             gap_threshold_s: float | None = None) -> dict[str, Any]:
    """Coverage of the frames by GPS and the gaps longer than the threshold (seconds from the first frame)."""
    frames = np.asarray(frame_stamps_ns, np.int64)
    if gps is None or len(gps) == 0 or len(frames) == 0:
        span = (frames[-1] - frames[0]) * 1e-9 if len(frames) else 0.0
        return {"coverage": 0.0, "max_gap_s": float(span), "threshold_s": gap_threshold_s, "gaps": [],
                "n_gaps": 0, "rate_hz": 0.0, "n_inside": 0}
    g = np.asarray(gps.stamps_ns, np.int64)
    dt_s = np.diff(g) * 1e-9
    median_dt = float(np.median(dt_s)) if len(dt_s) else 0.0
    threshold = gap_threshold_s if gap_threshold_s is not None else max(2.0, 3.0 * median_dt)
    # covered: a fix at or before and one at or after the frame, at most `threshold` apart
    after = np.searchsorted(g, frames, side="left")
    before = np.searchsorted(g, frames, side="right") - 1
    ok = (before >= 0) & (after < len(g))
    span_s = np.full(len(frames), np.inf)
    span_s[ok] = (g[np.minimum(after[ok], len(g) - 1)] - g[before[ok]]) * 1e-9
    covered = ok & (span_s <= threshold)
    # gaps inside the frame span, the ends included (GPS starting late or stopping early)
    f0, f1 = int(frames[0]), int(frames[-1])
    inside = g[(g >= f0) & (g <= f1)]
    edges = np.concatenate([[f0], inside, [f1]])
    steps = np.diff(edges) * 1e-9
    starts = (edges[:-1] - f0) * 1e-9
    long_ = np.flatnonzero(steps > threshold)
    gaps = [{"start_s": round(float(starts[i]), 3), "length_s": round(float(steps[i]), 3)} for i in long_]
    rate = (len(g) - 1) / ((g[-1] - g[0]) * 1e-9) if len(g) > 1 and g[-1] > g[0] else 0.0
    return {"coverage": float(covered.mean()), "max_gap_s": float(steps.max()) if len(steps) else 0.0,
            "threshold_s": float(threshold), "gaps": gaps[:MAX_LISTED_GAPS], "n_gaps": len(gaps),
            "rate_hz": float(rate), "n_inside": int(len(inside))}


def summarize(sequence: Sequence, format_name: str | None = None,
              gap_threshold_s: float | None = None) -> SequenceInfo:
    """Everything ``xpress-slam info`` shows about a sequence, without reading its images."""
    stamps = np.asarray(sequence.stamps_ns, np.int64)
    n = len(stamps)
    duration = float((stamps[-1] - stamps[0]) * 1e-9) if n > 1 else 0.0
    rate = (n - 1) / duration if duration > 0 else 0.0
    dt = np.diff(stamps) * 1e-9
    gps = gps_gaps(stamps, sequence.gps, gap_threshold_s)
    s = sequence.settings
    extra: dict[str, Any] = {
        "first_frame_utc": _iso(int(stamps[0])) if n else None,
        "last_frame_utc": _iso(int(stamps[-1])) if n else None,
        "frame_interval_s": ({"median": float(np.median(dt)), "min": float(dt.min()), "max": float(dt.max())}
                             if len(dt) else None),
        "frame_gaps": int(len(frame_gaps(stamps))),
        "min_range_m": s.min_range_m,
        "inverted_on_load": s.inverted,
        "gps_rate_hz": gps["rate_hz"],
        "gps_fixes_inside": gps["n_inside"],
        "gps_gap_threshold_s": gps["threshold_s"],
        "gps_gaps": gps["gaps"],
        "gps_n_gaps": gps["n_gaps"],
        "ground_truth": len(sequence.ground_truth) if sequence.ground_truth is not None else 0,
        "geodetic_origin": sequence.geodetic_origin,
    }
    for key, value in sequence.metadata.items():
        if isinstance(value, (str, int, float, bool)) or value is None:
            extra.setdefault(key, value)
        elif isinstance(value, dict) and all(isinstance(v, (str, int, float, bool)) for v in value.values()):
            extra.setdefault(key, value)
    return SequenceInfo(
        name=sequence.name,
        format=format_name or getattr(sequence, "format_name", type(sequence).__name__),
        n_frames=n,
        duration_s=duration,
        frame_rate_hz=float(rate),
        image_size_px=int(s.image_size_px),
        resolution_m=float(s.resolution_m),
        max_range_m=float(s.max_range_m),
        n_gps=len(sequence.gps) if sequence.gps is not None else 0,
        gps_coverage=gps["coverage"],
        gps_max_gap_s=gps["max_gap_s"],
        extra=extra,
    )
