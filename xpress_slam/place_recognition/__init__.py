"""Place recognition: XPRESS (the paper's method) and its baselines behind one interface.

    pr = make_place_recognizer("xpress", cfg.place_recognition)
    d = pr.describe(frame); pr.add(frame_id, d); pr.query(d, k=1, max_id=frame_id - 50)

Every ``query`` returns ``Match(frame_id, score, yaw_rad)`` best first, score higher = more similar
(on each method's own scale; ``pr.min_score`` is the method's default threshold for SLAM).
RadVLAD / FFT-RadVLAD take their vocabulary from ``pr.fit(descriptors)`` of a reference session, or
fit it on their own database as it grows.
"""

from __future__ import annotations

from typing import Callable

from ..errors import ConfigError
from .base import Match, NotFittedError, PlaceRecognizer
from .config import PlaceRecognitionConfig
from .radvlad import RadVladRecognizer
from .referee import RefereeRecognizer
from .scan_context import RingKeyRecognizer, ScanContextRecognizer
from .xpress import XpressDescriptor, XpressRecognizer, xpress_descriptor

_FACTORIES: dict[str, Callable[[PlaceRecognitionConfig], PlaceRecognizer]] = {
    "xpress": lambda c: XpressRecognizer(c),
    "ringkey": lambda c: RingKeyRecognizer(c),
    "scancontext": lambda c: ScanContextRecognizer(c),
    "referee": lambda c: RefereeRecognizer(c),
    "radvlad": lambda c: RadVladRecognizer(use_fft=False),
    "fft-radvlad": lambda c: RadVladRecognizer(use_fft=True),
}
METHODS: tuple[str, ...] = tuple(_FACTORIES)
"""Names accepted by ``make_place_recognizer``."""

DISPLAY_NAMES = {"xpress": "XPRESS", "ringkey": "RingKey", "scancontext": "ScanContext",
                 "referee": "ReFeree", "radvlad": "RadVLAD", "fft-radvlad": "FFT-RadVLAD"}


def make_place_recognizer(method: str, config: PlaceRecognitionConfig | None = None) -> PlaceRecognizer:
    """A fresh, empty database of one method, built from the place_recognition config section."""
    key = method.strip().lower()
    if key not in _FACTORIES:
        raise ConfigError(f"unknown place-recognition method {method!r} (known: {', '.join(METHODS)})")
    return _FACTORIES[key](config or PlaceRecognitionConfig())


__all__ = ["METHODS", "DISPLAY_NAMES", "Match", "NotFittedError", "PlaceRecognizer", "PlaceRecognitionConfig",
           "XpressDescriptor", "make_place_recognizer", "xpress_descriptor"]
