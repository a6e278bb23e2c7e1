"""``RigorConfig``: the whole run configuration, one section per stage key (house-style: config like
nerfstudio). Defaults are the paper's settings (the ``paper`` preset)."""
from __future__ import annotations

from pydantic import Field

from rigor.config.backends import DescriptorConfig, MaskerConfig, PredictorConfig
from rigor.config.base import Section
from rigor.config.capture_in import BagConfig, LevelConfig, StitchConfig
from rigor.config.schedule import ScheduleConfig
from rigor.config.localize import LocalizeConfig
from rigor.config.stages import (AlignConfig, BlocksConfig, FusionConfig, GraphConfig, RenderConfig,
                                 RepairConfig, RetrievalConfig, ScaleConfig, VerifyConfig)


class RigorConfig(Section):
    preset: str = Field("paper", description="name of the preset this config started from")
    render: RenderConfig = Field(default_factory=RenderConfig, description="four-view rendering")
    blocks: BlocksConfig = Field(default_factory=BlocksConfig, description="block layout")
    predictor: PredictorConfig = Field(default_factory=PredictorConfig, description="predictor backend")
    masker: MaskerConfig = Field(default_factory=MaskerConfig, description="masker backend")
    align: AlignConfig = Field(default_factory=AlignConfig, description="sequential block alignment")
    repair: RepairConfig = Field(default_factory=RepairConfig, description="rig fitting and repair")
    descriptor: DescriptorConfig = Field(default_factory=DescriptorConfig, description="descriptor backend")
    retrieval: RetrievalConfig = Field(default_factory=RetrievalConfig, description="loop retrieval")
    verify: VerifyConfig = Field(default_factory=VerifyConfig, description="loop verification")
    graph: GraphConfig = Field(default_factory=GraphConfig, description="Sim(3) pose graph")
    scale: ScaleConfig = Field(default_factory=ScaleConfig, description="metric scale from the camera height")
    fusion: FusionConfig = Field(default_factory=FusionConfig, description="owner-point fusion")
    bag: BagConfig = Field(default_factory=BagConfig, description="reading a ROS 2 bag of the dual-fisheye rig")
    stitch: StitchConfig = Field(default_factory=StitchConfig, description="fisheye pair -> equirect")
    level: LevelConfig = Field(default_factory=LevelConfig, description="IMU levelling of the equirect")
    schedule: ScheduleConfig = Field(default_factory=ScheduleConfig, description="when units run (never what "
                                     "they compute)")
    localize: LocalizeConfig = Field(
        default_factory=LocalizeConfig, description="the walk in the floor-plan frame and the plan factors")
