"""Config of: Scan-to-scan odometry (KISS-ICP on radar points)."""

from __future__ import annotations

from ..config_base import Section


class OdometryConfig(Section):
    """Scan-to-scan odometry (KISS-ICP on radar points)."""
