"""The base of every config section (pydantic): unknown keys are errors, values are validated."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Section(BaseModel):
    """A config section. YAML files override only the fields they name; the rest keep defaults."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)
