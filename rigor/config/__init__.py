"""The whole run configuration: one validated schema with named presets (house-style: config like nerfstudio).

``load_config(preset, yaml_path, overrides)`` = preset, then YAML, then CLI overrides (dotted keys).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import Field, ValidationError

from rigor.config.backends import DescriptorConfig, MaskerConfig, PredictorConfig
from rigor.config.base import Section
from rigor.config.simulator import SimulatorConfig
from rigor.config.stages import (AlignConfig, BlocksConfig, FusionConfig, GraphConfig, RenderConfig,
                                 RepairConfig, RetrievalConfig, VerifyConfig)
from rigor.errors import ConfigError

__all__ = ["RigorConfig", "PRESETS", "load_config", "SimulatorConfig"]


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
    fusion: FusionConfig = Field(default_factory=FusionConfig, description="owner-point fusion")


# Each preset is a nested dict of overrides on the defaults (= paper).
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    # Smaller views and maps for quick demos on 2 cores; the method is unchanged.
    "fast": {"render": {"width_px": 384, "height_px": 256},
             "predictor": {"simulated": {"process_width_px": 252, "process_height_px": 168}}},
    # DA3-Sequential: no loops, no repair (the reference's unrepaired chunk caches).
    "sequential": {"retrieval": {"mode": "none"}, "repair": {"action": "detect", "repair_loop_predictions": False}},
    # DA3-Legacy: single-view retrieval, every candidate accepted, no repair.
    "legacy": {"retrieval": {"mode": "single_view"}, "verify": {"enabled": False},
               "repair": {"action": "detect", "repair_loop_predictions": False}},
    # RIGOR without rig repair (paper Table 3): accepted rig corrections update neither the blocks nor the
    # joint loop predictions; everything else as paper.
    "no-repair": {"repair": {"action": "detect", "repair_loop_predictions": False}},
    # RIGOR with the reference's pose graph (reference §8): unit weights on every residual component, no
    # robust kernel, no loop consistency check, no pruning (issue 15's ablation of the graph).
    "paper-reference-graph": {"graph": {"weights": "unit", "robust_loss": "none", "consistency": False,
                                        "prune": False}},
}


def deep_merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = deep_merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def nested_to_dotted(nested: dict, prefix: str = "") -> dict[str, Any]:
    """``{"verify": {"scale_max": 1.3}}`` -> ``{"verify.scale_max": 1.3}`` (the inverse of dotted_to_nested)."""
    out: dict[str, Any] = {}
    for key, value in nested.items():
        name = f"{prefix}{key}"
        out.update(nested_to_dotted(value, name + ".") if isinstance(value, dict) else {name: value})
    return out


def dotted_to_nested(overrides: dict[str, Any]) -> dict:
    """``{"verify.scale_max": 1.3}`` -> ``{"verify": {"scale_max": 1.3}}``."""
    nested: dict = {}
    for key, value in overrides.items():
        node = nested
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = value
    return nested


def load_config(preset: str = "paper", yaml_path: str | Path | None = None,
                overrides: dict[str, Any] | None = None) -> RigorConfig:
    """Build the effective config: preset, then YAML file, then dotted overrides."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    doc = deep_merge({"preset": preset}, PRESETS[preset])
    if yaml_path is not None:
        try:
            loaded = yaml.safe_load(Path(yaml_path).read_text()) or {}
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(f"cannot read config {yaml_path}: {exc}") from exc
        if not isinstance(loaded, dict):
            raise ConfigError(f"config {yaml_path} must be a mapping at the top level")
        doc = deep_merge(doc, loaded)
    doc = deep_merge(doc, dotted_to_nested(overrides or {}))
    try:
        return RigorConfig.model_validate(doc)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise ConfigError(f"invalid config at {where}: {first['msg']}") from exc
