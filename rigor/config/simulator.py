"""Config of the simulated predictor (documented in docs/simulator.md)."""
from __future__ import annotations

from typing import Literal

from pydantic import Field

from rigor.config.base import Section


class SimulatorConfig(Section):
    noise: Literal["default", "gentle", "perfect"] = Field("default", description="error-model preset")
    process_width_px: int = Field(504, ge=8, description="width of the predicted maps")
    process_height_px: int = Field(336, ge=8, description="height of the predicted maps")
    metric: bool = Field(True, description="false gives every block an arbitrary scale")
    seed: int = Field(0, description="seed of the error model (combined with block content)")
