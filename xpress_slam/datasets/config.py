"""Config of dataset reading: format choice and overrides of the radar settings."""

from __future__ import annotations

from pydantic import Field

from ..config_base import Section


class DatasetConfig(Section):
    """How a dataset folder is read. ``None`` means: take it from the data (or the format's default)."""

    format: str = Field("auto", description="Reader name, or 'auto' to detect it from the folder.")
    resolution_m: float | None = Field(None, gt=0, description="Metres per pixel of the Cartesian image.")
    max_range_m: float | None = Field(None, gt=0)
    min_range_m: float | None = Field(None, ge=0, description="Blind zone radius.")
    inverted: bool | None = Field(None, description="Echoes dark on a bright background.")
    max_frames: int | None = Field(None, gt=0, description="Read only the first N frames.")
