from pathlib import Path

import numpy as np
import pytest
from eval_fixtures import make_room

from rigor.eval.config import EvalError, RoiConfig
from rigor.eval.roi import build_roi, floor_ceiling_from_cloud, footprint_from_floorplan, read_floorplan
from rigor.io.tum import read_tum

HILTI = Path(__file__).resolve().parents[3] / "shared" / "data" / "hilti"
RES = 0.1  # m / px of the tiny plans


def _plan() -> np.ndarray:
    """60 x 100 px (6 x 10 m) plan: a room with walls at columns 20 and 80, rows (from bottom) 10 and 50,
    a 0.6 m door gap in the left wall, a free room inside; everything else free."""
    img = np.full((60, 100), 255, np.uint8)
    rows_b = np.array([10, 50])
    for rb in rows_b:
        img[59 - rb, 20:81] = 0
    img[59 - 50:59 - 10 + 1, 20] = 0
    img[59 - 50:59 - 10 + 1, 80] = 0
    img[59 - 33:59 - 27, 20] = 255           # door rows 28..33 from the bottom
    return img


def test_footprint_walls_interior_and_margin():
    fp = footprint_from_floorplan(_plan(), RES, RoiConfig(margin_m=0.2, closing_radius_m=0.5))
    roi = build_roi(np.zeros((0, 3)), _plan(), RES, 0.0, 3.0, RoiConfig(margin_m=0.2, closing_radius_m=0.5))
    assert fp.shape == (60, 100)
    pts = np.array([[5.0, 3.0, 1.0],     # inside the room
                    [2.0, 3.05, 1.0],    # on the left wall, at the door: closed by the closing
                    [1.85, 2.0, 1.0],    # 0.15 m outside the wall: inside the 0.2 m margin
                    [1.7, 2.0, 1.0],     # 0.3 m outside: out
                    [9.0, 0.5, 1.0],     # outside the building
                    [5.0, 3.0, 3.2],     # above the ceiling + z margin
                    [5.0, 3.0, -0.04],   # within the floor's z margin
                    [-1.0, 3.0, 1.0]])   # outside the image
    np.testing.assert_array_equal(roi.contains(pts), [1, 1, 1, 0, 0, 0, 1, 0])


def test_door_leaks_without_closing():
    roi = build_roi(np.zeros((0, 3)), _plan(), RES, 0.0, 3.0, RoiConfig(margin_m=0.0, closing_radius_m=0.0))
    assert not roi.contains(np.array([[5.0, 3.0, 1.0]]))[0]
    assert roi.contains(np.array([[5.0, 1.0, 1.0]]))[0]   # the wall itself stays in


def test_partition_is_exact():
    rng = np.random.default_rng(0)
    pts = rng.uniform([-1, -1, -1], [11, 7, 4], (5000, 3))
    roi = build_roi(pts, _plan(), RES, 0.0, 3.0)
    inside = roi.contains(pts)
    assert 0 < inside.sum() < len(pts)
    assert len(pts[inside]) + len(pts[~inside]) == len(pts)


def test_floor_and_ceiling_from_histogram():
    room = make_room(0.05, seed=3) + np.array([0.0, 0.0, 12.37])   # a room on an upper storey
    f, c = floor_ceiling_from_cloud(room)
    assert abs(f - 12.37) < 5e-3 and abs(c - 15.37) < 5e-3
    with pytest.raises(EvalError, match="ceiling"):
        build_roi(room, None, RES, 3.0, 2.0)


def test_hilti_plan_footprint_holds_the_gt_walk():
    plan_path = HILTI / "floorplans" / "floor_1.png"
    if not plan_path.exists():
        pytest.skip(f"shared Hilti data not found at {HILTI}")
    plan = read_floorplan(plan_path)
    roi = build_roi(np.zeros((0, 3)), plan, 0.01, -10.0, 10.0)
    gt = read_tum(HILTI / "groundtruth" / "floor_1_2025-05-05_run_1.txt")
    inside = roi.contains(gt.positions)
    assert inside.mean() > 0.99, inside.mean()
    assert 0.3 < roi.footprint.mean() < 0.5      # the facade columns do not let the outside in
