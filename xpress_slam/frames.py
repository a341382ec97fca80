"""Reading a sequence's frames: the one way every frame loop does it.

A frame that cannot be read (``FrameReadError``: a corrupt or missing image) is logged once and
comes back as None; the loop decides what a missing frame means to it (the odometry predicts its
pose and counts it as skipped; the place-recognition experiment leaves it out). Any other error is
a bug and propagates. ``FrameReader`` reads the next frame in a background thread while the caller
works on this one (decoding releases the GIL) and shuts that thread down however the loop ends.
"""

from __future__ import annotations

import logging
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Iterable, Iterator

from .errors import FrameReadError
from .types import RadarFrame, Sequence

log = logging.getLogger(__name__)


def read_frame(sequence: Sequence, index: int) -> RadarFrame | None:
    """Frame ``index`` of ``sequence``, or None (logged) when it cannot be read."""
    try:
        return sequence[index]
    except FrameReadError as exc:
        log.warning("%s; skipped", exc)
        return None


def readable_frames(sequence: Sequence, indices: Iterable[int],
                    skipped: list[int] | None = None) -> Iterator[tuple[int, RadarFrame]]:
    """(index, frame) for each of ``indices`` that can be read; the others are appended to ``skipped``."""
    for i in indices:
        frame = read_frame(sequence, i)
        if frame is not None:
            yield i, frame
        elif skipped is not None:
            skipped.append(i)


class FrameReader:
    """The frames of a sequence in index order from ``start``; with ``prefetch`` the next one is read in
    a worker thread while the caller works on the current one. A context manager: leaving it shuts the
    worker down, whether the loop ended, broke off or raised."""

    def __init__(self, sequence: Sequence, start: int = 0, prefetch: bool = False):
        self.sequence = sequence
        self.next_index = int(start)
        self.prefetch = prefetch
        self._pool: ThreadPoolExecutor | None = None
        self._pending: Future | None = None

    def __enter__(self) -> FrameReader:
        if self.prefetch and self.next_index < len(self.sequence):
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="frame-reader")
            self._pending = self._pool.submit(read_frame, self.sequence, self.next_index)
        return self

    def __exit__(self, *exc_info: object) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = self._pending = None

    def read(self, index: int) -> RadarFrame | None:
        """Frame ``index`` (the next one in order), or None when it cannot be read."""
        if index != self.next_index:
            raise ValueError(f"frames are read in order: expected {self.next_index}, got {index}")
        self.next_index = index + 1
        if self._pending is None:
            return read_frame(self.sequence, index)
        frame = self._pending.result()
        self._pending = (self._pool.submit(read_frame, self.sequence, index + 1)
                         if index + 1 < len(self.sequence) else None)
        return frame
