"""Config of: Place recognition (XPRESS and baselines) and its evaluation."""

from __future__ import annotations

from ..config_base import Section


class PlaceRecognitionConfig(Section):
    """Place recognition (XPRESS and baselines) and its evaluation."""
