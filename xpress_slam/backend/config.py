"""Config of: Loop closure verification and the pose graph."""

from __future__ import annotations

from ..config_base import Section


class BackendConfig(Section):
    """Loop closure verification and the pose graph."""
