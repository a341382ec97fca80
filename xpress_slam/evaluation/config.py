"""Config of: Trajectory evaluation against GPS."""

from __future__ import annotations

from ..config_base import Section


class EvaluationConfig(Section):
    """Trajectory evaluation against GPS."""
