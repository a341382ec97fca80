"""Config of: Place recognition (XPRESS and baselines) and its evaluation.

Defaults follow the XPRESS paper (section III and the ablation, Table III) and, for the baselines,
their own papers as summarised in ``shared/reference/baselines.md``.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from ..config_base import Section


class XpressConfig(Section):
    """The XPRESS descriptor (paper III-A) and its retrieval (III-B)."""

    binary_threshold: int = Field(128, ge=0, le=255)
    """Pixels with intensity >= this are echoes (binarisation before CCL)."""
    clutter_k: float = Field(3.0, ge=0.0)
    """Not in the paper (which gives no threshold at all): also require each echo pixel to reach its
    range's sea-clutter level, median + clutter_k x (75th percentile - median) over azimuth
    (``radar.clutter``, the same level the point extraction uses). Without it the clutter round the
    own ship forms dozens of near-range clusters whose outlines - weighted ~1/r by the polar sum -
    carry most of V_ESS in every frame alike. 0 = the fixed threshold only (the paper as written)."""
    mask_blind_zone: bool = True
    """Zero everything inside the radar's minimum range (``RadarSettings.min_range_m``) first."""
    min_cluster_size_px: int = Field(150, ge=1)
    """Connected components (8-connectivity, the paper's N(p)) with fewer pixels are dropped. The paper
    gives no value; 150 px is about one radar resolution cell (1.5 deg beam x 22 m pulse) at 2.5 km
    on 3.25 m/px images (how it was chosen: docs/place_recognition.md): smaller clusters are mostly fragments and small targets
    near the detection limit, which come and go from turn to turn and move the cluster count. Scale
    it with the pixel area for other resolutions."""
    descriptor_size: int = Field(100, ge=2)
    """N, the number of range bins of V_ESS (the paper's 100)."""
    polar_histogram: Literal["curve", "image"] = "curve"
    """How V_ESS sums the polar ellipses: ``curve`` - the outline curves moved to (r, phi), the cells
    of an (n_azimuth x N) polar grid they pass through counted per range bin (the paper's equations);
    ``image`` - the drawn outline image I_cart resampled to polar and summed over azimuth, i.e. each
    outline pixel weighted 1/r, so that near-range clusters dominate (docs/place_recognition.md)."""
    n_azimuth: int = Field(180, ge=8)
    """Azimuth cells of the polar grid of ``polar_histogram = curve`` (180 = 2 degrees, about the X-band
    beam width; cells finer than the pixels of small images make V_ESS jumpy)."""
    ellipse_thickness_px: int = Field(1, ge=1)
    """Line width of the ellipse outlines drawn into I_cart (``polar_histogram = image`` and figures)."""
    cluster_count_tolerance: int = Field(10, ge=0)
    """p: candidates satisfy |l_F - l_Q| <= p (the paper's 10; larger = more candidates, slower)."""
    cluster_count_relative: float = Field(0.5, ge=0.0)
    """Not in the paper: the window grows with the query's count, |l_F - l_Q| <= max(p, r l_Q). Weather
    adds or removes clusters in proportion to what a frame holds (a shower over an island group
    breaks up or hides several), so a fixed p excludes the true match of a busy frame while it
    suits a sparse one. 0 = the paper's fixed window (docs/weather.md)."""
    cluster_count_fallback: bool = True
    """Not in the paper: when the window holds no database frame at all, search the whole database
    instead of returning nothing. False = the paper's behaviour."""
    brute_force_max: int = Field(1 << 20, ge=0)
    """Candidate sets up to this size are scored by one matrix product, larger ones by the
    per-cluster-count KD-trees (the same exact answer); 0 forces the trees."""
    rebuild_fraction: float = Field(0.1, gt=0.0)
    """The sorted index is rebuilt when the frames added since exceed this fraction of it."""


class ScanContextConfig(Section):
    """Radar Scan Context (Kim et al. 2020) and its ring key."""

    n_rings: int = Field(40, ge=2)
    """Range bins of the resized polar image (the radar variant: 40)."""
    n_sectors: int = Field(120, ge=4)
    """Azimuth bins (the radar variant: 120); yaw resolution is 360 / n_sectors degrees."""
    n_candidates: int = Field(10, ge=1)
    """Ring-key nearest neighbours re-ranked by the full column-shift distance."""
    mask_blind_zone: bool = True


class RefereeConfig(Section):
    """ReFeree (Kim et al. 2024): free space counted per range (R-ReFeree) and per sector (A-ReFeree)."""

    n_azimuth: int = Field(360, ge=8)
    """Azimuth rows of the polar image the detector runs on."""
    detection_threshold: int = Field(128, ge=0, le=255)
    """An absolute intensity floor for a detection."""
    cfar_window_px: int = Field(32, ge=3)
    """Cell-averaging CFAR along range: training window (bins) of the local mean."""
    cfar_factor: float = Field(2.0, gt=0.0)
    """A cell is a detection if it exceeds cfar_factor x the local mean (and the threshold)."""
    n_range_windows: int = Field(42, ge=2)
    """R-ReFeree length: free-azimuth counts summed over this many windows of range bins."""
    n_sectors: int = Field(45, ge=4)
    """A-ReFeree sectors (40 to 50 in the paper); yaw resolution is 360 / n_sectors degrees."""
    mask_blind_zone: bool = True


class RadVladConfig(Section):
    """RadVLAD and FFT-RadVLAD (Gadd and Newman 2024)."""

    n_azimuth: int = Field(360, ge=8)
    """Azimuth rows of the polar scan; each row is one local descriptor."""
    n_range: int = Field(512, ge=8)
    """Each azimuth row is resized to this many range values (512 in the paper)."""
    n_clusters: int = Field(64, ge=2)
    """k-means vocabulary size (64 in the paper): the VLAD has n_clusters x n_range values."""
    max_training_rows: int = Field(50_000, ge=100)
    """k-means is fitted on at most this many rows drawn (seeded) from the training descriptors."""
    kmeans_iterations: int = Field(30, ge=1)
    seed: int = 0
    vocabulary_stride: int = Field(5, ge=1)
    """The evaluation fits the vocabulary on every n-th frame of the database session."""
    fit_min_frames: int = Field(10, ge=1)
    """Without a reference session (SLAM, multi-session) the vocabulary is fitted on the database's own
    frames once it holds this many (10 keyframes = the 50-frame recent window at the default keyframe
    spacing; queries before then return no match) ..."""
    refit_growth: float = Field(2.0, gt=1.0)
    """... fitted again each time the database has grown by this factor ..."""
    refit_max_frames: int = Field(160, ge=1)
    """... until it holds this many frames; then the vocabulary stays. Until then every frame's rows
    (n_azimuth x n_range floats) are kept to recompute its VLAD with the new vocabulary."""


class PrEvaluationConfig(Section):
    """The paper's place-recognition protocol (IV-B/C)."""

    query_stride: int = Field(5, ge=1)
    """Queries are every n-th frame (the paper: 5)."""
    revisit_radius_m: float = Field(100.0, gt=0.0)
    """A match is true when the two GPS positions are within this distance (ablation: 10/50/200)."""
    exclude_recent_frames: int = Field(50, ge=0)
    """Intra-session: database frames newer than query - n are not considered (not a loop)."""
    exclude_recent_s: float = Field(0.0, ge=0.0)
    """Intra-session: also exclude database frames less than this many seconds before the query
    (0 = frame window only); the stricter of the two windows applies."""
    sweep_descriptor_sizes: list[int] = Field(default_factory=lambda: [10, 20, 100])
    sweep_cluster_tolerances: list[int] = Field(default_factory=lambda: [1, 10, 100])
    sweep_revisit_radii_m: list[float] = Field(default_factory=lambda: [10.0, 50.0, 200.0])
    sweep_min_cluster_sizes_px: list[int] = Field(default_factory=list)
    """Extra XPRESS sensitivity rows (not in the paper's Table III); empty = none."""
    sweep_binary_thresholds: list[int] = Field(default_factory=list)
    """Extra XPRESS sensitivity rows (not in the paper's Table III); empty = none."""
    sweep_clutter_k: list[float] = Field(default_factory=list)
    """Extra XPRESS sensitivity rows (``xpress.clutter_k``; 0 = the paper's fixed threshold)."""
    sweep_polar_histograms: list[Literal["curve", "image"]] = Field(default_factory=list)
    """Extra XPRESS sensitivity rows (``xpress.polar_histogram``)."""


class PlaceRecognitionConfig(Section):
    """Place recognition (XPRESS and baselines) and its evaluation."""

    method: Literal["xpress", "ringkey", "scancontext", "referee", "radvlad", "fft-radvlad"] = "xpress"
    """The method the SLAM pipeline uses for loop candidates."""
    xpress: XpressConfig = Field(default_factory=XpressConfig)
    scan_context: ScanContextConfig = Field(default_factory=ScanContextConfig)
    referee: RefereeConfig = Field(default_factory=RefereeConfig)
    radvlad: RadVladConfig = Field(default_factory=RadVladConfig)
    evaluation: PrEvaluationConfig = Field(default_factory=PrEvaluationConfig)
