"""The whole run configuration: one validated schema with named presets (house-style: config like nerfstudio).

``load_config(preset, yaml_path, overrides)`` = preset, then YAML, then CLI overrides (dotted keys);
``preset_config(name)`` / ``PRESET_CONFIGS`` = the presets as validated, frozen ``RigorConfig`` objects.
The field reference, generated from the models, is ``docs/configuration.md`` (``scripts/config_docs.py``).
"""
from __future__ import annotations

from rigor.config.loading import (PRESET_CONFIGS, deep_merge, dotted_to_nested, load_config, nested_to_dotted,
                                  preset_config)
from rigor.config.presets import PRESET_SUMMARIES, PRESETS
from rigor.config.schema import RigorConfig
from rigor.config.simulator import SimulatorConfig

__all__ = ["RigorConfig", "PRESETS", "PRESET_SUMMARIES", "PRESET_CONFIGS", "preset_config", "load_config",
           "deep_merge", "dotted_to_nested", "nested_to_dotted", "SimulatorConfig"]
