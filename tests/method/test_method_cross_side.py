"""Dense cross-side check in the joint frame."""
import math

import numpy as np
import pytest

from rigor.config.stages import CrossSideConfig
from rigor.method.loops.cross_side import CrossSideResult, cross_side_check, even_indices, passes, select_side


def corridor(length_m=10.0, half_width_m=1.0, height_m=3.0, step=0.1):
    """Non-planar corridor grid (floor, ceiling, two walls), points at voxel centres of 0.1 m voxels."""
    zs = (np.arange(int(length_m / step)) + 0.5) * step
    xs = (np.arange(-int(half_width_m / step), int(half_width_m / step)) + 0.5) * step
    ys = (np.arange(int(height_m / step)) + 0.5) * step
    floor = np.stack(np.meshgrid(xs, [ys[-1]], zs), -1).reshape(-1, 3)
    ceil = np.stack(np.meshgrid(xs, [ys[0]], zs), -1).reshape(-1, 3)
    left = np.stack(np.meshgrid([xs[0]], ys, zs), -1).reshape(-1, 3)
    right = np.stack(np.meshgrid([xs[-1]], ys, zs), -1).reshape(-1, 3)
    return np.concatenate([floor, ceil, left, right])


@pytest.fixture(scope="module")
def sides():
    rng = np.random.default_rng(0)
    a = corridor()
    conf = rng.uniform(0.5, 2.0, len(a))
    b = a + rng.uniform(-0.004, 0.004, a.shape)
    return a, conf, b


def test_jittered_corridor_passes(sides):
    a, conf, b = sides
    cfg = CrossSideConfig()
    r = cross_side_check(a, conf, b, conf.copy(), cfg)
    assert r.status == "ok"
    assert r.mutual_count >= 600 and r.mutual_rmse_m < 0.01
    assert r.overlap_ab == 1.0 and r.overlap_ba == 1.0
    assert passes(r, cfg) == []


def test_shifted_corridor_fails_on_distances_and_overlaps(sides):
    a, conf, b = sides
    cfg = CrossSideConfig()
    r = cross_side_check(a, conf, b + np.array([8.0, 0.0, 0.0]), conf, cfg)
    assert r.status == "ok"
    reasons = passes(r, cfg)
    for why in ("cross_side_mutual_rmse", "cross_side_mutual_median", "cross_side_overlap_ab",
                "cross_side_overlap_ba"):
        assert why in reasons
    assert reasons == sorted(reasons, key=["cross_side_mutual_count", "cross_side_mutual_rmse",
                                           "cross_side_mutual_median", "cross_side_overlap_ab",
                                           "cross_side_overlap_ba"].index)


def test_all_nan_side_is_insufficient(sides):
    a, conf, _ = sides
    cfg = CrossSideConfig()
    r = cross_side_check(a, conf, np.full_like(a, np.nan), conf, cfg)
    assert r.status == "insufficient_points" and r.n_points_b == 0
    assert passes(r, cfg) == ["cross_side_data"]
    assert passes(CrossSideResult.not_run(), cfg) == ["cross_side_data"]


def test_bounded_and_deterministic(sides):
    a, conf, b = sides
    cfg = CrossSideConfig(max_points=100, preselect_factor=2, confidence_quantile=0.0, min_points=50)
    r1 = cross_side_check(a, conf, b, conf, cfg)
    r2 = cross_side_check(a, conf, b, conf, cfg)
    assert r1 == r2
    assert r1.n_candidates_a == 200 and r1.n_points_a <= 100 and r1.n_points_b <= 100
    assert list(even_indices(10, 4)) == [0, 2, 5, 7] and list(even_indices(3, 4)) == [0, 1, 2]


def test_voxel_keeps_the_most_confident_point_and_filters():
    cfg = CrossSideConfig(confidence_quantile=0.0)
    pts = np.array([[0.01, 0.01, 0.01], [0.05, 0.05, 0.05], [0.5, 0.5, 0.5], [0.9, 0.9, 0.9], [np.nan, 0, 0]])
    conf = np.array([1.0, 3.0, 0.0, 2.0, 5.0])  # conf 0 (masked) and the NaN point are dropped
    sel, n = select_side(pts, conf, cfg)
    assert n == 5
    np.testing.assert_allclose(sel, [[0.05, 0.05, 0.05], [0.9, 0.9, 0.9]])
    sel_q, _ = select_side(pts, conf, CrossSideConfig(confidence_quantile=0.75))
    assert len(sel_q) == 1  # only the top quantile of the finite, positive-confidence candidates


def test_json_has_fixed_order_and_round_trips(sides):
    a, conf, b = sides
    r = cross_side_check(a, conf, b, conf, CrossSideConfig())
    d = r.to_json()
    assert list(d)[:3] == ["status", "n_candidates_a", "n_candidates_b"]
    assert CrossSideResult.from_json(d) == r
    nr = CrossSideResult.not_run().to_json()
    assert list(nr) == list(d) and nr["status"] == "not_run" and nr["mutual_rmse_m"] is None
    assert math.isnan(CrossSideResult.from_json(nr).overlap_ab)
