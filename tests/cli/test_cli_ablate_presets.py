"""`rigor ablate --preset fast`: the base preset's settings lie under every ablation preset, --set wins."""
from __future__ import annotations

import pytest

from rigor.cli import build_parser
from rigor.cli.ablate import base_overrides
from rigor.cli.options import config_from_args
from rigor.errors import ConfigError


def test_base_preset_lies_under_every_ablation_preset():
    args = build_parser().parse_args(["ablate", "cap", "--out", "o", "--preset", "fast",
                                      "--set", "render.width_px=200"])
    args.set = base_overrides(args.preset) + list(args.set)
    for preset in ("sequential", "no-repair", "paper"):
        args.preset = preset
        cfg = config_from_args(args, synthetic=True)
        assert cfg.render.width_px == 200  # the user's --set wins over the base
        assert cfg.render.height_px == 256 and cfg.predictor.simulated.process_width_px == 252  # fast's sizes
        assert cfg.preset == preset
    assert cfg.retrieval.mode == "cyclic" and cfg.repair.action == "repair"  # paper's method kept
    args.preset = "sequential"
    assert config_from_args(args, synthetic=True).retrieval.mode == "none"


def test_an_ablation_preset_as_base_is_refused():
    with pytest.raises(ConfigError, match="--presets"):
        base_overrides("sequential")
    assert base_overrides("paper") == []
