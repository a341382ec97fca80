"""Config of: Radar image -> 2-D points (detector, gating, subsampling)."""

from __future__ import annotations

from ..config_base import Section


class PointsConfig(Section):
    """Radar image -> 2-D points (detector, gating, subsampling)."""
