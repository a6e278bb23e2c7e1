"""The evaluate unit finds the floor plan a synthetic floor-plan capture was built from (its ROI)."""
from __future__ import annotations

import logging

from rigor.pipeline.units_eval import floorplan_of


def test_floorplan_world_gives_its_plan_and_resolution(tmp_path):
    plan = tmp_path / "plan.png"
    plan.write_bytes(b"png")
    world = {"kind": "floorplan", "plan": str(plan), "resolution_m": 0.02, "crop_m": [0, 0, 1, 1]}
    assert floorplan_of(world) == (str(plan), 0.02)


def test_other_worlds_have_no_plan():
    assert floorplan_of({"kind": "loop", "ring_x_m": 11.0}) == (None, 0.01)
    assert floorplan_of({}) == (None, 0.01)


def test_a_missing_plan_file_warns_and_evaluates_without_roi(tmp_path, caplog):
    world = {"kind": "floorplan", "plan": str(tmp_path / "gone.png"), "resolution_m": 0.01}
    with caplog.at_level(logging.WARNING):
        assert floorplan_of(world) == (None, 0.01)
    assert "without the floor-plan ROI" in caplog.text
