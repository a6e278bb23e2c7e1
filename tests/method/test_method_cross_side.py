"""Dense cross-side check in the joint frame: the reference mechanics (every point, ``structure_check=False``)
and the structure check that floor, ceiling and a column grid cannot fool (issue 15 item 4)."""
import math

import numpy as np
import pytest

from rigor.config.stages import CrossSideConfig
from rigor.method.loops.cross_side import CrossSideResult, cross_side_check, even_indices, passes, select_side
from rigor.method.loops.dominant_planes import dominant_planes

EVERY_POINT = CrossSideConfig(structure_check=False)  # the reference behaviour


def corridor(length_m=10.0, half_width_m=1.0, height_m=3.0, step=0.1):
    """Corridor grid (floor, ceiling, two walls: planes only), points at voxel centres of 0.1 m voxels."""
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
    cfg = EVERY_POINT
    r = cross_side_check(a, conf, b, conf.copy(), cfg)
    assert r.status == "ok"
    assert r.mutual_count >= 600 and r.mutual_rmse_m < 0.01
    assert r.overlap_ab == 1.0 and r.overlap_ba == 1.0
    assert passes(r, cfg) == []


def test_shifted_corridor_fails_on_distances_and_overlaps(sides):
    a, conf, b = sides
    cfg = EVERY_POINT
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
    cfg = CrossSideConfig(max_points=100, preselect_factor=2, confidence_quantile=0.0, min_points=50,
                          structure_check=False)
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
    r = cross_side_check(a, conf, b, conf, EVERY_POINT)
    d = r.to_json()
    assert list(d)[:3] == ["status", "n_candidates_a", "n_candidates_b"]
    assert CrossSideResult.from_json(d) == r
    nr = CrossSideResult.not_run().to_json()
    assert list(nr) == list(d) and nr["status"] == "not_run" and nr["mutual_rmse_m"] is None
    assert math.isnan(CrossSideResult.from_json(nr).overlap_ab)


# --- structure check (issue 15 item 4) ------------------------------------------------------------------------
PITCH_X_M, PITCH_Y_M, HALF_M, HEIGHT_M, RANGE_M, STEP_M = 6.0, 12.0, 0.4, 3.0, 8.0, 0.05


def hall(cams: list[np.ndarray], rng: np.random.Generator, noise_m: float = 0.01) -> np.ndarray:
    """What cameras at ``cams`` see of a pillar hall: floor (z = 0) and ceiling (z = 3 m) within 8 m, square
    columns 0.8 m wide on a regular 6 m x 12 m grid (centres at (3 + 6 i, 3 + 12 j)) within 8 m, only the faces
    turned towards a camera (as a predictor's point map has them). (M, 3) points on a 5 cm lattice + noise."""
    pts = []
    g = np.arange(-RANGE_M, RANGE_M, STEP_M) + STEP_M / 2
    s = np.arange(-HALF_M, HALF_M, STEP_M) + STEP_M / 2
    S, Z = (m.ravel() for m in np.meshgrid(s, np.arange(0, HEIGHT_M, STEP_M) + STEP_M / 2))
    grid = [(3 + PITCH_X_M * i, 3 + PITCH_Y_M * j) for i in range(-3, 4) for j in range(-2, 3)]
    for c in cams:
        X, Y = (m.ravel() for m in np.meshgrid(c[0] + g, c[1] + g))
        disc = np.hypot(X - c[0], Y - c[1]) <= RANGE_M
        pts += [np.c_[X[disc], Y[disc], np.full(disc.sum(), z)] for z in (0.0, HEIGHT_M)]
        for centre in (xy for xy in grid if np.hypot(xy[0] - c[0], xy[1] - c[1]) <= RANGE_M):
            for axis in (0, 1):
                for sign in (-1.0, 1.0):
                    if sign * (c[axis] - centre[axis]) <= HALF_M:
                        continue  # the face is turned away from this camera (or edge-on)
                    face = np.empty((len(S), 3))
                    face[:, axis] = centre[axis] + sign * HALF_M
                    face[:, 1 - axis], face[:, 2] = centre[1 - axis] + S, Z
                    pts.append(face)
    p = np.unique(np.round(np.concatenate(pts) / STEP_M).astype(np.int64), axis=0) * STEP_M
    return p + rng.normal(0.0, noise_m, p.shape)


@pytest.fixture(scope="module")
def pillar_hall():
    """Side a; side b correctly placed (cameras 0.2 m away); side b displaced by one column pitch along a row
    of columns (a wrong placement that superimposes b's floor, ceiling and column grid on a's). The cameras
    walk along a row, between two of its columns: each column shows the face turned to them, so the
    displaced copy puts the opposite faces where a saw columns. (Where every column shows the same faces,
    a grid displaced by exactly one pitch is the same scene, and no geometric check can tell.)"""
    rng = np.random.default_rng(3)
    cams = [np.array([x, 3.0, 1.5]) for x in (-0.6, 0.0, 0.6)]
    a = hall(cams, rng)
    right = hall([c + np.array([0.2, -0.1, 0.0]) for c in cams], rng)
    wrong = hall(cams, rng) + np.array([PITCH_X_M, 0.0, 0.0])
    return a, right, wrong


def _check(a, b, cfg):
    r = cross_side_check(a, np.ones(len(a)), b, np.ones(len(b)), cfg)
    return r, passes(r, cfg)


def test_column_grid_displaced_by_one_pitch_fools_only_the_reference(pillar_hall):
    a, _, wrong = pillar_hall
    ref, ref_reasons = _check(a, wrong, EVERY_POINT)
    assert ref_reasons == [] and ref.overlap_ab > 0.45  # floor and ceiling agree, so every check passes
    new, reasons = _check(a, wrong, CrossSideConfig())
    assert new.status == "ok" and new.n_planes_a == 2 and new.n_planes_b == 2  # floor and ceiling left out
    assert new.n_structure_a < 0.1 * new.n_points_a  # what is left: the columns
    assert new.overlap_ab == ref.overlap_ab  # the reference statistics are unchanged
    assert new.structure_overlap_ab < 0.1 and new.structure_overlap_ba < 0.1
    assert reasons == ["cross_side_structure_overlap_ab", "cross_side_structure_overlap_ba"]


def test_correctly_placed_pillar_hall_passes_both(pillar_hall):
    a, right, _ = pillar_hall
    for cfg in (EVERY_POINT, CrossSideConfig()):
        r, reasons = _check(a, right, cfg)
        assert reasons == [] and r.overlap_ab > 0.9 and r.overlap_ba > 0.9 and r.mutual_median_m < 0.08
    r, _ = _check(a, right, CrossSideConfig())
    assert 200 < r.n_structure_a < r.n_points_a
    assert r.structure_overlap_ab > 0.8 and r.structure_overlap_ba > 0.8


def test_reference_setting_skips_the_structure(pillar_hall):
    a, right, _ = pillar_hall
    r, _ = _check(a, right, EVERY_POINT)
    assert r.n_planes_a == 0 and r.n_structure_a == 0 and math.isnan(r.structure_overlap_ab)


def test_planes_only_scene_has_no_structure(sides):
    a, conf, b = sides
    r = cross_side_check(a, conf, b, conf, CrossSideConfig())
    assert r.status == "insufficient_structure" and r.n_planes_a == 4  # floor, ceiling and both walls
    assert passes(r, CrossSideConfig()) == ["cross_side_structure"]  # the reference checks pass
    assert passes(r, EVERY_POINT) == []
    assert math.isnan(r.structure_overlap_ab) and CrossSideResult.from_json(r.to_json()) == r


def test_dominant_planes_leave_the_column_and_are_deterministic():
    rng = np.random.default_rng(5)
    xy = rng.uniform(-4, 4, (6000, 2))
    floor = np.c_[xy, rng.normal(0, 0.02, 6000)]
    ceiling = np.c_[xy[:4000], 3.0 + rng.normal(0, 0.02, 4000)]
    wall = np.c_[rng.uniform(-4, 4, 2000), np.full(2000, 4.0), rng.uniform(0, 3, 2000)]
    column = np.c_[rng.uniform(0.9, 1.1, (300, 2)), rng.uniform(0.3, 2.7, 300)]  # 0.2 m thick, off every plane
    pts = np.concatenate([floor, ceiling, wall, column])
    planar, n = dominant_planes(pts, max_planes=6, min_fraction=0.05, distance_m=0.1)
    assert n == 3 and planar[:12000].mean() > 0.99 and not planar[12000:].any()
    again, _ = dominant_planes(pts, max_planes=6, min_fraction=0.05, distance_m=0.1)
    assert np.array_equal(planar, again)
    two, n2 = dominant_planes(pts, max_planes=2, min_fraction=0.05, distance_m=0.1)
    assert n2 == 2 and two[:10000].mean() > 0.99 and two[10000:12000].mean() < 0.1  # largest first: floor, ceiling
    assert not two[12000:].any()
    none, n0 = dominant_planes(pts, max_planes=0, min_fraction=0.05, distance_m=0.1)
    assert n0 == 0 and not none.any()


def _select_side_reference(points, conf, cfg):
    """select_side as first written: lexsort over the three voxel coordinates (the oracle)."""
    idx = even_indices(len(points), cfg.max_points * cfg.preselect_factor)
    p, c = points[idx], conf[idx]
    ok = np.isfinite(p).all(axis=1) & np.isfinite(c) & (c > cfg.min_confidence)
    p, c = p[ok], c[ok]
    p, c = p[c >= np.quantile(c, cfg.confidence_quantile)], c[c >= np.quantile(c, cfg.confidence_quantile)]
    vox = np.floor(p / cfg.voxel_m).astype(np.int64)
    order = np.lexsort((-c, vox[:, 2], vox[:, 1], vox[:, 0]))
    v_sorted = vox[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = np.any(v_sorted[1:] != v_sorted[:-1], axis=1)
    p = p[order[first]]
    return p[even_indices(len(p), cfg.max_points)], len(idx)


@pytest.mark.parametrize("n,scale", [(5000, 1.0), (40000, 3.0), (300, 1e17)])  # last: no one-int64 key
def test_select_side_equals_the_three_coordinate_lexsort(n, scale):
    rng = np.random.default_rng(5)
    pts = rng.normal(size=(n, 3)) * scale
    pts[::7] = pts[::7].round(1)  # many points in shared voxels
    conf = rng.integers(0, 20, n).astype(np.float64)  # ties in confidence: the stable order decides
    pts[3], conf[5] = np.nan, np.inf
    cfg = CrossSideConfig(max_points=1000, preselect_factor=4, min_points=100, min_mutual=100)
    sel, k = select_side(pts, conf, cfg)
    ref, k_ref = _select_side_reference(pts, conf, cfg)
    assert k == k_ref and len(sel) > 50
    np.testing.assert_array_equal(sel, ref)
