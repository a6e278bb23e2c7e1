"""Config sections of the backends: chosen by a ``kind`` literal (docs/architecture.md §4)."""
from __future__ import annotations

from typing import Literal

from pydantic import Field

from rigor.config.base import Ordered, Section, ordered_fields
from rigor.config.simulator import SimulatorConfig


class DA3Config(Section):
    weights: str | None = Field(None, description="local checkpoint dir (config.json + model.safetensors)")
    hub_id: str | None = Field(None, description="Hugging Face id, used only if weights is unset and online")
    process_res: int = Field(504, ge=14, description="longest processed side (upper_bound_resize)")
    ref_view_strategy: str = Field("saddle_balanced", description="DA3 reference-view strategy")
    device: str = Field("auto", description="auto | cpu | cuda | cuda:N")
    dtype: Literal["auto", "float32", "float16", "bfloat16"] = Field("auto", description="autocast dtype")


class PredictorConfig(Section):
    kind: Literal["simulated", "da3"] = Field("simulated", description="which predictor")
    simulated: SimulatorConfig = Field(default_factory=SimulatorConfig, description="simulator settings")
    da3: DA3Config = Field(default_factory=DA3Config, description="Depth Anything 3 settings")


class ClassicalDescriptorConfig(Section):
    grid: int = Field(4, ge=1, description="cells per side of the gradient-orientation grid")
    orientation_bins: int = Field(8, ge=2, description="orientation histogram bins per cell")
    colour_bins: int = Field(4, ge=1, description="bins per channel of the colour histogram")
    image_size_px: int = Field(128, ge=16, description="square resize before description")


class SaladConfig(Section):
    weights: str | None = Field(None, description="path of dino_salad.ckpt")
    image_size_px: int = Field(336, ge=14, description="square resize (multiple of 14)")
    batch_size: int = Field(32, ge=1, description="images per forward")
    device: str = Field("auto", description="auto | cpu | cuda")


class DescriptorConfig(Section):
    kind: Literal["classical", "salad"] = Field("classical", description="which descriptor")
    classical: ClassicalDescriptorConfig = Field(default_factory=ClassicalDescriptorConfig, description="classical")
    salad: SaladConfig = Field(default_factory=SaladConfig, description="SALAD settings")


class GroundedSamConfig(Section):
    detector_weights: str | None = Field(None, description="local Grounding DINO dir")
    segmenter_weights: str | None = Field(None, description="local SAM 2 dir")
    prompt: str = Field("person.helmet.", description="detector text prompt")
    box_threshold: float = Field(0.3, description="box score threshold")
    text_threshold: float = Field(0.3, description="text score threshold")
    close_radius_px: int = Field(3, ge=0, description="morphological close radius")
    dilate_radius_px: int = Field(5, ge=0, description="dilation radius")
    detector_short_side_px: int = Field(800, ge=16, description="Grounding DINO input: shorter side resized to this")
    detector_max_side_px: int = Field(1333, ge=16, description="Grounding DINO input: longer side capped at this")
    device: str = Field("auto", description="auto | cpu | cuda")

    _ordered = ordered_fields(Ordered("detector_short_side_px", "detector_max_side_px"))


class MaskerConfig(Section):
    kind: Literal["oracle", "none", "hog", "grounded-sam"] = Field("oracle", description="which masker")
    static_mask: str | None = Field(None, description="equirect device mask PNG (nonzero = suppress)")
    grounded_sam: GroundedSamConfig = Field(default_factory=GroundedSamConfig, description="Grounded-SAM")
