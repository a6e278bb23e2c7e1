"""The named presets: each is a nested dict of overrides on the defaults (= ``paper``), laid under the YAML
file and the ``--set`` overrides by :func:`rigor.config.load_config`. Kept as overrides, not as finished
configs, so what lies on top still composes field by field (e.g. ``predictor.simulated.noise`` refills the
error fields a preset did not set). The validated configs are ``rigor.config.PRESET_CONFIGS``."""
from __future__ import annotations

from typing import Any

# The authors' pose graph: unit weights on every residual component, no robust kernel, no loop consistency
# check, no pruning (docs/method.md, "Pose graph").
REFERENCE_GRAPH: dict[str, Any] = {"weights": "unit", "robust_loss": "none", "consistency": False, "prune": False}

PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "fast": {"render": {"width_px": 384, "height_px": 256},
             "predictor": {"simulated": {"process_width_px": 252, "process_height_px": 168}}},
    "sequential": {"retrieval": {"mode": "none"}, "repair": {"action": "detect", "repair_loop_predictions": False}},
    # the reference's baseline verifies every candidate: no budget (retrieval.max_per_window)
    "legacy": {"retrieval": {"mode": "single_view", "max_per_window": None}, "verify": {"enabled": False},
               "repair": {"action": "detect", "repair_loop_predictions": False}, "graph": REFERENCE_GRAPH},
    "no-repair": {"repair": {"action": "detect", "repair_loop_predictions": False}},
    "paper-reference-graph": {"graph": REFERENCE_GRAPH},
}

# One line per preset for the CLI and docs/configuration.md (the paper's names in docs/method.md).
PRESET_SUMMARIES: dict[str, str] = {
    "paper": "RIGOR with the paper's settings (every default) and our weighted, robust pose graph",
    "fast": "smaller views and maps for quick demos on 2 cores; the method is unchanged",
    "sequential": "DA3-Sequential: no loops, no repair (the reference's unrepaired chunk caches)",
    "legacy": "DA3-Legacy: single-view retrieval, every candidate accepted, no repair, the authors' pose graph",
    "no-repair": "RIGOR without rig repair (paper Table 3): accepted rig corrections update neither the blocks "
                 "nor the joint loop predictions; everything else as paper",
    "paper-reference-graph": "RIGOR with the authors' pose graph (unit weights, no kernel, no loop consistency "
                             "check, no pruning): the ablation of our graph",
}
