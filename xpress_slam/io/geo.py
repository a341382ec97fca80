"""Trajectories as GeoJSON and GPX (WGS84 latitude/longitude), for QGIS, geojson.io and chart plotters.

The local east-north metres of a run become latitude/longitude through ``geodesy.LocalFrame`` about
the sequence's geodetic origin, the inverse of the projection that turned the GPS into metres.
"""

from __future__ import annotations

import json
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..geodesy import LocalFrame
from ..types import Trajectory


def _lat_lon(frame: LocalFrame, traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    return frame.to_geodetic(np.asarray(traj.x, float), np.asarray(traj.y, float))


def write_geojson(path: str | Path, tracks: dict[str, Trajectory], origin: tuple[float, float],
                  sigmas_m: dict[str, np.ndarray] | None = None) -> Path:
    """A FeatureCollection with one LineString per track (``[lon, lat]`` order, as GeoJSON wants).

    ``tracks`` are in the local ENU frame about ``origin`` = (lat, lon); each feature carries its
    name, the number of poses and the first and last stamp (ISO 8601, UTC); a track with ``sigmas_m``
    (one per pose: the position's standard deviation along its worst direction, m) carries them as
    ``sigma_m``, a list beside the coordinates.
    """
    frame = LocalFrame(*origin)
    features = []
    for name, traj in tracks.items():
        if len(traj) == 0:
            continue
        lat, lon = _lat_lon(frame, traj)
        properties = {"name": name, "n_poses": int(len(traj)), "start": _iso(traj.stamps_ns[0]),
                      "end": _iso(traj.stamps_ns[-1])}
        if sigmas_m is not None and name in sigmas_m:
            properties["sigma_m"] = [round(float(v), 3) for v in sigmas_m[name]]
        features.append({
            "type": "Feature",
            "properties": properties,
            "geometry": {"type": "LineString",
                         "coordinates": [[round(float(a), 8), round(float(b), 8)] for a, b in zip(lon, lat)]},
        })
    path = Path(path)
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}) + "\n")
    return path


def write_gpx(path: str | Path, tracks: dict[str, Trajectory], origin: tuple[float, float]) -> Path:
    """A GPX 1.1 file with one track per trajectory, each point with its time (gpxpy)."""
    import gpxpy.gpx

    frame = LocalFrame(*origin)
    gpx = gpxpy.gpx.GPX()
    gpx.creator = "xpress_slam"
    for name, traj in tracks.items():
        if len(traj) == 0:
            continue
        lat, lon = _lat_lon(frame, traj)
        track = gpxpy.gpx.GPXTrack(name=name)
        segment = gpxpy.gpx.GPXTrackSegment()
        segment.points = [gpxpy.gpx.GPXTrackPoint(float(a), float(b), time=_time(t))
                          for a, b, t in zip(lat, lon, traj.stamps_ns)]
        track.segments.append(segment)
        gpx.tracks.append(track)
    path = Path(path)
    path.write_text(gpx.to_xml(version="1.1"))
    return path


def write_tracks(run_dir: str | Path, tracks: dict[str, Trajectory], origin: tuple[float, float] | None,
                 stem: str = "tracks", sigmas_m: dict[str, np.ndarray] | None = None) -> dict[str, Path]:
    """``<stem>.geojson`` (with ``sigmas_m`` per pose of the tracks that have them) and ``<stem>.gpx`` of
    the ENU ``tracks``; nothing without a geodetic origin."""
    if origin is None or not tracks:
        return {}
    run_dir = Path(run_dir)
    return {"geojson": write_geojson(run_dir / f"{stem}.geojson", tracks, origin, sigmas_m),
            "gpx": write_gpx(run_dir / f"{stem}.gpx", tracks, origin)}


def _time(stamp_ns: int) -> datetime:
    return datetime.fromtimestamp(int(stamp_ns) * 1e-9, tz=timezone.utc)


def _iso(stamp_ns: int) -> str:
    return _time(stamp_ns).isoformat().replace("+00:00", "Z")
