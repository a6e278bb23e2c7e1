"""Shared base for every config model: extra fields forbidden, frozen, a description on every field."""
from __future__ import annotations

from pydantic import BaseModel, ConfigDict


class Section(BaseModel):
    """Base of all config sections (pydantic v2, ``extra="forbid"``, ``frozen=True``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
