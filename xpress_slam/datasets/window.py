"""A window of frames of any sequence: frames ``start .. start + count - 1`` of it (KISS-ICP's ``--jump``).

Frame ``k`` of the window is frame ``start + k`` of the sequence; stamps, GPS, ground truth, the
geodetic origin and the settings are the sequence's own, so results keep their real timestamps.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import DataError
from ..types import RadarFrame, Sequence, frame_index


class FrameWindow:
    """A ``Sequence`` made of a contiguous run of another sequence's frames."""

    def __init__(self, sequence: Sequence, start: int = 0, count: int | None = None):
        n = len(sequence)
        if start < 0 or start >= n:
            raise DataError(f"start frame {start} is outside the sequence's 0..{n - 1}",
                            getattr(sequence, "root", sequence.name))
        stop = n if count is None else min(n, start + int(count))
        self.sequence = sequence
        self.start, self.stop = int(start), int(stop)
        self.name = sequence.name
        self.settings = sequence.settings
        self.stamps_ns = np.asarray(sequence.stamps_ns, np.int64)[self.start:self.stop]
        self.gps = sequence.gps
        self.ground_truth = sequence.ground_truth
        self.geodetic_origin = sequence.geodetic_origin
        self.metadata: dict[str, Any] = {**getattr(sequence, "metadata", {}), "start_frame": self.start}

    def __len__(self) -> int:
        return self.stop - self.start

    def __getitem__(self, index: int) -> RadarFrame:
        return self.sequence[self.start + frame_index(index, len(self))]

    def __getattr__(self, name: str) -> Any:  # root, reader specifics
        if name == "sequence":
            raise AttributeError(name)
        return getattr(self.sequence, name)


def frame_window(sequence: Sequence, start: int = 0, count: int | None = None) -> Sequence:
    """``sequence`` itself when the window is all of it, else a ``FrameWindow``."""
    if start == 0 and (count is None or count >= len(sequence)):
        return sequence
    return FrameWindow(sequence, start, count)
