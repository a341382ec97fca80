"""Config of: Radar image -> 2-D points (detector, gating, subsampling)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..config_base import Section


class PointsConfig(Section):
    """Radar image -> 2-D points (detector, gating, subsampling).

    The image is resampled to polar (azimuth x range) and each azimuth is searched along range. The
    default detector keeps the *leading edge* of each echo (the first bin of a run of bins above the
    threshold): an X-band echo is smeared tens of metres in range by the pulse length and the
    antenna's beam, but its near edge is where the target really is, and it moves with the ship.
    """

    detector: Literal["leading_edge", "k_strongest", "cfar"] = Field(
        "leading_edge", description="leading_edge (near edge of each echo), k_strongest or cfar.")
    """leading_edge: the near edge of each echo run; k_strongest: the k brightest bins per azimuth;
    cfar: the leading edge of cell-averaging CFAR detections."""
    threshold: float = Field(90.0, ge=0, le=255, description="Intensity (0-255) of an echo bin (the floor under "
                             "the CFAR threshold).")
    clutter_k: float = Field(3.0, ge=0, description="Per-range threshold median + k x (p75 - median) over azimuth; "
                             "0 = fixed.")
    """leading_edge: the threshold of each range bin is raised to median + clutter_k x (75th percentile -
    median) of that bin over azimuth, so that sea clutter round the ship gives no edges; 0 = the
    fixed threshold only."""
    k_per_azimuth: int = Field(2, ge=1, description="Points kept per azimuth: the k nearest edges (or k strongest "
                               "bins).")
    min_echo_azimuth_deg: float = Field(1.0, ge=0, description="An echo spans at least this azimuth (opening: "
                                        "clutter spikes are narrower).")
    """A morphological opening: real echoes are smeared over the beam width (1-2 deg for X-band),
    sea-clutter spikes and streaks are narrower."""
    range_offset_m: float | None = Field(None, description="Range calibration subtracted from every detection; "
                                         "None = half the pulse length.")
    """The pulse smears each echo outward, so a threshold crossing lies part-way up a ramp that starts
    at the target's near face: edges sit up to one pulse length (c tau / 2) too far out, on average
    about half of it, which makes the odometry over-estimate motion past features abeam. None = half
    the radar's pulse_length_m (dataset settings; 0 when unknown); 0 = off."""


class ClutterFilterConfig(Section):
    """The shared clutter front-end (``radar.clutter.ClutterFilter``): keeps compact strong returns
    (land faces, vessels, buoys) and zeroes diffuse clutter (rain, sea) in every frame before any
    stage (point extraction, XPRESS, the baselines) uses it.

    An echo starts where a cell (smoothed over about a resolution cell) rises ``margin_db`` above the
    mean of the cells in front of it (a leading-window log-CA-CFAR over range and azimuth: the land
    face's water, or the rain or sea around it); it then continues outward while it stays
    ``radar.clutter.HOLD_DB`` above that level (an island's body behind its face). Rain and sea clutter rise
    gently and fill their own training window, so they never start an echo. Intensities are
    display counts; ``counts_per_db`` converts (a log display of 25 dB over 255 counts: 10.2).
    """

    enabled: bool = Field(False, description="Pass every frame through the front-end (configs/weather.yaml "
                          "turns it on).")
    """Off by default: in clear weather it costs a little (docs/weather.md)."""
    margin_db: float = Field(7.0, gt=0, description="Rise over the leading-window mean that starts an echo.")
    counts_per_db: float = Field(10.2, gt=0, description="Display counts per dB of echo power.")
    scan_correlation: bool = Field(False, description="Keep an echo only where a neighbouring turn saw one "
                                   "too (needs a sequence).")
    """Scan-to-scan correlation: sea spikes and speckle decorrelate from one turn to the next, land
    and moored vessels stay. Applied by ``datasets.filtered``; a single image is filtered alone. Off
    by default: it removes more clutter but costs land recall, and place recognition and odometry
    in weather were about even with it (docs/weather.md); ``configs/weather_scan.yaml`` turns it on."""
    scan_neighbours: Literal["either", "both", "previous"] = Field(
        "either", description="Which neighbouring turns must confirm: either, both, or previous (causal).")
    """either: the previous or the next turn (offline; a dropped turn on one side costs nothing);
    both: the two of them (stricter); previous: the previous turn only (online use)."""
