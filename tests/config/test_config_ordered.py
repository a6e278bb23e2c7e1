"""Ordered pairs (rigor/config/base.py: Ordered, ordered_fields): every pair of fields that must be ordered
is checked, each out-of-order value is refused naming both fields, and equal values pass unless strict."""
from __future__ import annotations

import pytest
from pydantic import BaseModel, ValidationError

from rigor.config import RigorConfig
from rigor.config.backends import GroundedSamConfig
from rigor.config.base import ordered_pairs
from rigor.config.localize import LocalizeConfig
from rigor.config.simulator import SimulatorConfig
from rigor.config.stages import AlignConfig, BlocksConfig, CrossSideConfig, VerifyConfig
from rigor.eval.config import EvalConfig, IcpConfig

# (model, low, high, out of order, at the boundary); strict pairs must refuse the boundary.
CASES = [
    (BlocksConfig, "overlap_views", "size_views", {"size_views": 16, "overlap_views": 20},
     {"size_views": 16, "overlap_views": 16}),
    (AlignConfig, "min_points", "max_points", {"min_points": 200, "max_points": 100},
     {"min_points": 100, "max_points": 100}),
    (CrossSideConfig, "min_points", "max_points", {"max_points": 100, "min_points": 101},
     {"max_points": 100, "min_points": 100}),
    (CrossSideConfig, "min_mutual", "max_points", {"max_points": 100, "min_mutual": 101},
     {"max_points": 100, "min_mutual": 100}),
    (VerifyConfig, "scale_min", "scale_max", {"scale_min": 1.3}, {"scale_min": 1.25}),
    (GroundedSamConfig, "detector_short_side_px", "detector_max_side_px", {"detector_short_side_px": 1400},
     {"detector_short_side_px": 1333}),
    (SimulatorConfig, "nonmetric_scale_min", "nonmetric_scale_max", {"nonmetric_scale_min": 5.0},
     {"nonmetric_scale_min": 4.0}),
    (SimulatorConfig, "outlier_rot_min_deg", "outlier_rot_max_deg", {"outlier_rot_max_deg": 4.0},
     {"outlier_rot_max_deg": 5.0}),
    (SimulatorConfig, "outlier_offset_min_frac", "outlier_offset_max_frac", {"outlier_offset_min_frac": 0.6},
     {"outlier_offset_min_frac": 0.5}),
    (IcpConfig, "min_pairs", "max_points", {"min_pairs": 101, "max_points": 100},
     {"min_pairs": 100, "max_points": 100}),
    (IcpConfig, "scale_range[0]", "scale_range[1]", {"scale_range": (2.0, 0.5)}, {"scale_range": (1.0, 1.0)}),
    (LocalizeConfig, "fine_cell_m", "coarse_cell_m", {"fine_cell_m": 0.3}, {"fine_cell_m": 0.2}),
    (LocalizeConfig, "fine_truncate_m", "coarse_truncate_m", {"fine_truncate_m": 1.5}, {"fine_truncate_m": 1.0}),
]
STRICT = {(BlocksConfig, "overlap_views", "size_views")}


def _sections(model: type[BaseModel]) -> set[type[BaseModel]]:
    found = {model}
    for field in model.model_fields.values():
        if isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel):
            found |= _sections(field.annotation)
    return found


def test_the_cases_cover_every_declared_pair():
    declared = {(m, p.low, p.high) for m in _sections(RigorConfig) | _sections(EvalConfig) for p in ordered_pairs(m)}
    assert declared == {(m, lo, hi) for m, lo, hi, _, _ in CASES}


@pytest.mark.parametrize("model, low, high, bad, edge", CASES, ids=[f"{c[0].__name__}.{c[1]}" for c in CASES])
def test_out_of_order_is_refused_and_the_boundary_follows_strictness(model, low, high, bad, edge):
    with pytest.raises(ValidationError) as info:
        model(**bad)
    error = info.value.errors()[0]
    assert error["type"] == "ordered_fields"
    assert error["msg"].startswith(f"{low} (") and f"must be {'<' if (model, low, high) in STRICT else '<='} " \
        f"{high} (" in error["msg"] and error["msg"].endswith(f"lower {low} or raise {high}")
    if (model, low, high) in STRICT:
        with pytest.raises(ValidationError, match="must be <"):
            model(**edge)
    else:
        model(**edge)
    model()  # the defaults are in order


def test_zero_max_points_means_all_and_skips_the_align_pair():
    assert AlignConfig(max_points=0, min_points=10**6).min_points == 10**6


def test_a_noise_preset_fills_values_before_the_pairs_are_checked():
    """The simulator's presets are filled first (mode="before"), so an explicit max below the preset's min
    is refused and an explicit value inside the preset's range passes."""
    with pytest.raises(ValidationError, match="outlier_rot_min_deg"):
        SimulatorConfig(noise="gentle", outlier_rot_max_deg=1.0)
    assert SimulatorConfig(noise="perfect", outlier_rot_min_deg=40.0).outlier_rot_min_deg == 40.0
