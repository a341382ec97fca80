"""A sequence seen through the shared clutter front-end (``radar.clutter.ClutterFilter``).

The SLAM pipeline, ``pr-eval`` and ``odometry`` read every sequence through ``with_clutter_filter``
(``XpressSlamConfig.clutter_filter``), so the point extraction, XPRESS and the baselines all see the
same clutter-free frames; readers themselves return the frames as stored.

With ``scan_correlation`` a frame's detections are kept only where a neighbouring turn (the previous
or the next one, ``scan_neighbours``) saw an echo too, after warping that turn onto this one by the
ego-motion registered between the two images (``radar.clutter.turn_alignment``): the wrapper has no
odometry. A neighbour more than ``scan_max_gap_turns`` antenna turns away in time (a dropped turn)
is none; a frame with no neighbour keeps its single-frame result.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np

from ..radar.clutter import MIN_INTENSITY, ClutterFilter, scan_correlate, turn_alignment, upscale_alignment
from ..errors import FrameReadError
from ..radar.config import ClutterFilterConfig
from ..types import RadarFrame

log = logging.getLogger(__name__)

# Scan-to-scan correlation: values chosen on the simulator's weather scenarios (docs/weather.md), not settings
SCAN_TOLERANCE_M = 16.0
"""How far a neighbouring turn's echo may lie and still confirm one (registration error, shear)."""
SCAN_COMPONENT_SHARE = 0.5
"""A connected echo this much confirmed is kept whole (1: pixel by pixel): the single-frame
detector misses a few pixels of a land face from one turn to the next."""
SCAN_MAX_GAP_TURNS = 1.5
"""A neighbour further than this many antenna turns in time is none (a dropped turn leaves no
neighbour on that side; with none on either, the single-frame result)."""
SCAN_DOWNSAMPLE = 4
"""Downsampling of the images the turns' ego-motion is registered on."""

CACHED_TURNS = 4
"""Single-frame results kept (reading in order computes each frame's once for its two neighbours)."""


@dataclass
class _Turn:
    frame: RadarFrame
    detections: np.ndarray
    """Boolean: the single-frame detections."""
    small: np.ndarray
    """float32: the detected echoes downsampled (``scan_downsample``), registered between turns."""


class ClutterFilteredSequence:
    """Satisfies ``types.Sequence``: the wrapped sequence's frames with diffuse clutter zeroed."""

    def __init__(self, sequence: Any, config: ClutterFilterConfig):
        self.sequence = sequence
        self.config = config
        self.filter = ClutterFilter(config)
        self.metadata = {**getattr(sequence, "metadata", {}), "clutter_filter": config.model_dump(mode="json")}
        self._turns: OrderedDict[int, _Turn] = OrderedDict()
        self._lock = threading.RLock()  # a prefetching reader thread and the caller may both read

    def __getattr__(self, name: str) -> Any:  # name, settings, stamps_ns, gps, ground_truth, root, ...
        if name in ("sequence", "_turns", "_lock"):
            raise AttributeError(name)
        return getattr(self.sequence, name)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_lock", None)
        return {**state, "_turns": OrderedDict()}  # worker processes recompute what they read

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._lock = threading.RLock()

    def __len__(self) -> int:
        return len(self.sequence)

    def __getitem__(self, index: int) -> RadarFrame:
        if index < 0:
            index += len(self)
        with self._lock:
            turn = self._turn(index)
            keep = self.keep_mask(index)
        return replace(turn.frame, image=np.where(keep, turn.frame.image, 0).astype(turn.frame.image.dtype))

    def keep_mask(self, index: int) -> np.ndarray:
        """Boolean mask of the pixels of frame ``index`` the front-end keeps (detections confirmed by a
        neighbouring turn, and the pixels too dark to judge)."""
        with self._lock:
            return self.confirmed(index) | (self._turn(index).frame.image < MIN_INTENSITY)

    def confirmed(self, index: int) -> np.ndarray:
        """The detections of frame ``index`` after the scan-to-scan correlation (if configured)."""
        with self._lock:
            return self._confirmed(index)

    def _confirmed(self, index: int) -> np.ndarray:
        cfg = self.config
        turn = self._turn(index)
        if not cfg.scan_correlation:
            return turn.detections
        sides = {"either": (-1, 1), "both": (-1, 1), "previous": (-1,)}[cfg.scan_neighbours]
        neighbours = []
        for side in sides:
            other = self._neighbour(index, side)
            if other is None:
                continue
            k = SCAN_DOWNSAMPLE
            affine = upscale_alignment(turn_alignment(other.small, turn.small), k) if k > 1 else \
                turn_alignment(other.small, turn.small)
            neighbours.append((other.detections, affine))
        tolerance_px = SCAN_TOLERANCE_M / turn.frame.settings.resolution_m
        return scan_correlate(turn.detections, neighbours, tolerance_px, require_all=cfg.scan_neighbours == "both",
                              component_share=SCAN_COMPONENT_SHARE)

    def _neighbour(self, index: int, side: int) -> _Turn | None:
        j = index + side
        if not 0 <= j < len(self):
            return None
        turn = self._turn(index)
        try:
            other = self._turn(j)
        except FrameReadError as exc:  # a corrupt or missing neighbour is no neighbour
            log.debug("frame %d: neighbour %d unreadable (%s)", index, j, exc)
            return None
        period_ns = turn.frame.settings.rotation_period_s * 1e9
        if abs(other.frame.stamp_ns - turn.frame.stamp_ns) > SCAN_MAX_GAP_TURNS * period_ns:
            log.debug("frame %d: turn %d is %.1f turns away, no neighbour on that side", index, j,
                      abs(other.frame.stamp_ns - turn.frame.stamp_ns) / period_ns)
            return None
        return other

    def _turn(self, index: int) -> _Turn:
        turn = self._turns.get(index)
        if turn is not None:
            self._turns.move_to_end(index)
            return turn
        frame = self.sequence[index]
        s = frame.settings
        det = self.filter.detections(frame.image, s.resolution_m, s.min_range_m)
        k = SCAN_DOWNSAMPLE
        echoes = np.where(det, frame.image, 0).astype(np.float32)
        small = echoes if k <= 1 else cv2.resize(echoes, (echoes.shape[1] // k, echoes.shape[0] // k),
                                                 interpolation=cv2.INTER_AREA)
        turn = _Turn(frame, det, small)
        self._turns[index] = turn
        while len(self._turns) > CACHED_TURNS:
            self._turns.popitem(last=False)
        return turn

    def __repr__(self) -> str:
        return f"ClutterFilteredSequence({self.sequence!r})"


def with_clutter_filter(sequence: Any, config: ClutterFilterConfig) -> Any:
    """The sequence through the front-end when ``config.enabled`` (never wrapped twice), else itself."""
    if not config.enabled or "clutter_filter" in getattr(sequence, "metadata", {}):
        return sequence
    return ClutterFilteredSequence(sequence, config)
