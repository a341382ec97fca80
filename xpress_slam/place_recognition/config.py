"""Config of: place recognition (XPRESS and the baselines) and the ``pr-eval --sweep`` ablation grid.

Defaults follow the XPRESS paper (section III and the ablation, Table III) and, for the baselines,
their own papers as summarised in ``shared/reference/baselines.md``. How a match is judged (the
revisit radius, the query stride) is ``evaluation.place_recognition``.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..config_base import Section


class XpressConfig(Section):
    """The XPRESS descriptor (paper III-A) and its retrieval (III-B)."""

    binary_threshold: int = Field(128, ge=0, le=255, description="Pixels with intensity >= this are echoes "
                                  "(binarisation before CCL).")
    clutter_k: float = Field(3.0, ge=0.0, description="Echo pixels must also reach their range's clutter level "
                             "(as points); 0 = off.")
    """Not in the paper (which gives no threshold at all): each echo pixel must reach its range's
    sea-clutter level, median + clutter_k x (75th percentile - median) over azimuth
    (``radar.clutter``, the same level the point extraction uses). Without it the clutter round the
    own ship forms dozens of near-range clusters whose outlines - weighted ~1/r by the polar sum -
    carry most of V_ESS in every frame alike."""
    min_cluster_size_px: int = Field(150, ge=1, description="Clusters (8-connected) with fewer pixels are dropped; "
                                     "scale with pixel area.")
    """The paper gives no value; 150 px is about one radar resolution cell (1.5 deg beam x 22 m pulse)
    at 2.5 km on 3.25 m/px images (how it was chosen: docs/place_recognition.md): smaller clusters
    are mostly fragments and small targets near the detection limit, which come and go from turn to
    turn and move the cluster count."""
    descriptor_size: int = Field(100, ge=2, description="N, the number of range bins of V_ESS (the paper's 100).")
    polar_histogram: Literal["curve", "image"] = Field(
        "curve", description="V_ESS from the outline curves ('curve', the paper) or drawn outlines.")
    """``curve`` - the outline curves moved to (r, phi), the cells of an (xpress.CURVE_AZIMUTHS x N) polar grid
    they pass through counted per range bin (``xpress.CURVE_AZIMUTHS``); ``image`` - the drawn outline image I_cart resampled to
    polar and summed over azimuth, i.e. each outline pixel weighted 1/r, so that near-range clusters
    dominate (docs/place_recognition.md)."""
    cluster_count_tolerance: int = Field(10, ge=0, description="p: candidates satisfy |l_F - l_Q| <= p (the "
                                         "paper's 10).")
    cluster_count_relative: float = Field(0.5, ge=0.0, description="r: the window is |l_F - l_Q| <= max(p, r l_Q); 0 = "
                                          "the paper's fixed p.")
    """Not in the paper: weather adds or removes clusters in proportion to what a frame holds (a
    shower over an island group breaks up or hides several), so a fixed p excludes the true match of
    a busy frame while it suits a sparse one (docs/weather.md)."""
    cluster_count_fallback: bool = Field(True, description="Search the whole database when the window holds no "
                                         "frame (False = paper).")
    query_shifts: bool = Field(False, description="Also describe each query from shifted own-ship positions "
                               "(inter-session).")
    """Not in the paper. V_ESS is a histogram over range from the own ship, so two passes tens of metres
    apart describe one place differently. With this on, a query's ellipses are also summed over range
    from centres on rings about the own ship (``xpress.QUERY_SHIFTS``), the
    database searched once per centre and each frame scored by its best cosine over the centres. Off
    within a session (its laps lie close); ``multi_session.shifted_queries`` turns it on between
    sessions (docs/multi_session.md)."""


class PlaceRecognitionConfig(Section):
    """Place recognition: which method proposes loop candidates, and each method's settings."""

    method: Literal["xpress", "ringkey", "scancontext", "referee", "radvlad", "fft-radvlad"] = Field(
        "xpress", description="The method the SLAM pipeline uses for loop candidates.")
    xpress: XpressConfig = Field(default_factory=XpressConfig, description="XPRESS (the paper's method).")
