"""A sequence whose radar settings carry the sensor's timing as stated or as found from its first turns.

Which of ``TIMING_FIELDS`` (intra-scan motion, rotation sense, stamp moment) a sequence *states*: those its
reader lists under ``metadata['timing_stated']`` (MOANA's and the simulator's ``radar_meta.yaml`` radar
section, a folder's or bag's ``radar.yaml``; nothing for Pohang or a MOANA recording without the file) and
those the config's ``dataset`` section sets. The rest are *assumed* by the reader; with
``dataset.timing: auto`` (the default) ``with_found_timing`` reads the first ``CALIBRATION_TURNS`` turns,
finds them (``odometry.timing.calibrate_timing``) and applies each one found with enough confidence.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Any

from ..errors import FrameReadError
from .timing import CALIBRATION_TURNS, MIN_TURNS, TimingCalibration, calibrate_timing
from ..types import TIMING_FIELDS, TIMING_STATED, RadarFrame, RadarSettings

log = logging.getLogger(__name__)

TIMING_KEY = "timing"
"""``metadata`` key of the timing record (``timing_record``), also written to metrics.json."""


class TimedSequence:
    """Satisfies ``types.Sequence``: the wrapped sequence's frames with ``settings`` in place of its own."""

    def __init__(self, sequence: Any, settings: RadarSettings, record: dict[str, Any]):
        self.sequence = sequence
        self.settings = settings
        self.metadata = {**getattr(sequence, "metadata", {}), TIMING_KEY: record}

    def __getattr__(self, name: str) -> Any:  # name, stamps_ns, gps, ground_truth, root, ...
        if name == "sequence":
            raise AttributeError(name)
        return getattr(self.sequence, name)

    def __len__(self) -> int:
        return len(self.sequence)

    def __getitem__(self, index: int) -> RadarFrame:
        return replace(self.sequence[index], settings=self.settings)

    def __repr__(self) -> str:
        return f"TimedSequence({self.sequence!r})"


def stated_timing(sequence: Any, dataset_config: Any) -> dict[str, str]:
    """Per stated item of ``TIMING_FIELDS``: 'files' or 'config' (the config wins)."""
    stated = {k: "files" for k in getattr(sequence, "metadata", {}).get(TIMING_STATED, [])}
    stated.update({k: "config" for k in TIMING_FIELDS if getattr(dataset_config, k, None) is not None})
    return stated


def _first_frames(sequence: Any, n: int) -> list[RadarFrame]:
    frames = []
    for i in range(len(sequence)):
        if len(frames) == n:
            break
        try:
            frames.append(sequence[i])
        except FrameReadError:
            continue
    return frames


def find_timing(sequence: Any, config: Any) -> TimingCalibration | None:
    """The calibration of the sequence's first turns (None when it has too few readable ones)."""
    frames = _first_frames(sequence, CALIBRATION_TURNS)
    if len(frames) < MIN_TURNS:
        log.warning("%s: %d readable turns, too few to find the radar's timing; assumed as the reader says",
                    getattr(sequence, "name", "?"), len(frames))
        return None
    return calibrate_timing(frames, config.points)  # no poses yet: the stamp moment stays assumed


def timing_record(settings: RadarSettings, sources: dict[str, str],
                  calibration: TimingCalibration | None) -> dict[str, Any]:
    """The JSON-ready record: each item's value and source ('files', 'config', 'found', 'assumed'), the
    calibration's confidences and scores when it ran."""
    record: dict[str, Any] = {k: getattr(settings, k) for k in TIMING_FIELDS}
    record["source"] = {k: sources.get(k, "assumed") for k in TIMING_FIELDS}
    record["calibration"] = calibration.to_dict() if calibration is not None else None
    return record


def with_found_timing(sequence: Any, config: Any) -> Any:
    """The sequence with its timing stated (files, config) or found (``dataset.timing: auto``); itself when
    nothing changes and it is already recorded."""
    if TIMING_KEY in getattr(sequence, "metadata", {}):  # already timed (perhaps under another wrapper)
        return sequence
    sources = stated_timing(sequence, config.dataset)
    settings = replace(sequence.settings, **{k: getattr(config.dataset, k) for k, s in sources.items()
                                             if s == "config"})
    calibration = None
    if config.dataset.timing == "auto" and len(sources) < len(TIMING_FIELDS):
        calibration = find_timing(sequence, config)
        if calibration is not None:
            unstated = [k for k in TIMING_FIELDS if k not in sources]
            settings = calibration.apply(settings, unstated)
            sources.update({k: "found" for k in unstated if calibration.settled(k)})
            log.info("%s: radar timing from the first turns: %s; used: %s", sequence.name, calibration.describe(),
                     ", ".join(f"{k} = {getattr(settings, k)} ({sources.get(k, 'assumed')})" for k in TIMING_FIELDS))
    return TimedSequence(sequence, settings, timing_record(settings, sources, calibration))


def timed(sequence: Any, config: Any) -> tuple[Any, Any]:
    """``with_found_timing`` and the config that states what it found (what a run folder's config.yaml holds)."""
    sequence = with_found_timing(sequence, config)
    return sequence, timing_config(config, sequence)


def timing_config(config: Any, sequence: Any) -> Any:
    """``config`` with the timing a ``TimedSequence`` found written into its ``dataset`` section (the
    effective config of a run states what the run used, so that running it again reads the same)."""
    record = getattr(sequence, "metadata", {}).get(TIMING_KEY)
    if not record:
        return config
    found = {k: record[k] for k in TIMING_FIELDS if record["source"][k] == "found"}
    if not found:
        return config
    return config.model_copy(update={"dataset": config.dataset.model_copy(update=found)})
