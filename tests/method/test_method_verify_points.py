"""The verifier back-projects only the pixels the cross-side check preselects; same points and verdict as
back-projecting every pixel first (the reference's order of work)."""
from __future__ import annotations

import math

import numpy as np

from rigor.config.stages import CrossSideConfig
from rigor.core.prediction import BlockPrediction
from rigor.geometry.camera import intrinsics_from_hfov
from rigor.geometry.so3 import rot_y
from rigor.method.loops.cross_side import cross_side_check, even_indices
from rigor.method.loops.verify import preselected_points, world_points


def _pred(seed: int, n: int = 5, h: int = 30, w: int = 40) -> tuple[BlockPrediction, np.ndarray]:
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        T[i, :3, :3] = rot_y(0.3 * i + rng.normal(0, 0.05))
        T[i, :3, 3] = rng.normal(0, 0.5, 3)
    K = np.stack([intrinsics_from_hfov(w, h, 90.0 + 3 * i) for i in range(n)])
    depth = rng.uniform(0.5, 6.0, (n, h, w)).astype(np.float32)
    conf = rng.uniform(0.0, 3.0, (n, h, w)).astype(np.float32)
    return BlockPrediction(depth, conf, K, T, np.zeros((n, h, w, 3), np.uint8)), T


def test_preselected_points_are_the_full_backprojection_rows():
    pred, T = _pred(0)
    for limit in (7, 1000, 10 ** 6):  # sparse, typical, more than every pixel
        pts, conf = preselected_points(pred, T, limit)
        idx = even_indices(pred.depth.size, limit)
        np.testing.assert_allclose(pts, world_points(pred, T).reshape(-1, 3)[idx], rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(conf, pred.conf.reshape(-1)[idx])


def test_cross_side_verdict_is_unchanged_by_preselecting_first():
    cfg = CrossSideConfig(max_points=300, preselect_factor=2, voxel_m=0.2, min_points=10, min_mutual=10,
                          min_structure_points=10)
    (pa, Ta), (pb, Tb) = _pred(1), _pred(2)
    limit = cfg.max_points * cfg.preselect_factor
    full = cross_side_check(world_points(pa, Ta).reshape(-1, 3), pa.conf.reshape(-1),
                            world_points(pb, Tb).reshape(-1, 3), pb.conf.reshape(-1), cfg).to_json()
    fast = cross_side_check(*preselected_points(pa, Ta, limit), *preselected_points(pb, Tb, limit), cfg).to_json()
    assert full["status"] == "ok" and full.keys() == fast.keys()
    for k, v in full.items():
        if isinstance(v, float) and math.isfinite(v):
            assert math.isclose(v, fast[k], rel_tol=1e-9, abs_tol=1e-12), k
        else:
            assert v == fast[k], k
