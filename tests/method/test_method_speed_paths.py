"""The fast code paths of the back end: exact for integer work (voxel counts, pixel selection), within
floating-point tolerance of the plain formulations they replace (another CPU or BLAS gives other last bits)."""
from __future__ import annotations

import numpy as np

from rigor.config.stages import FusionConfig
from rigor.geometry.sim3 import Sim3
from rigor.method.fuse.cleanup import _OFFSETS, dense_table, occupied_voxels, voxel_grid, voxel_keys
from rigor.method.fuse.fusion import block_rng, fusion_threshold, owner_points, sample_eligible
from rigor.method.sim3_fit import _huber_energy, _residuals, weighted_sim3


def test_dense_and_sparse_neighbour_counts_match_brute_force():
    rng = np.random.default_rng(1)
    pts = np.concatenate([rng.normal(size=(3000, 3)) * 0.2, rng.uniform(-1, 1, size=(300, 3))]).astype(np.float32)
    cfg = FusionConfig(cleanup_voxel_m=0.05, cleanup_min_points=2, cleanup_min_neighbors=4)
    origin, dims = voxel_grid(pts.min(axis=0), pts.max(axis=0), cfg.cleanup_voxel_m)
    keys = np.sort(voxel_keys(pts, cfg.cleanup_voxel_m, origin, dims))
    table = dense_table(dims, len(keys))
    assert table is not None
    occ_d, ok_d = occupied_voxels(keys, dims, cfg, table)
    occ_s, ok_s = occupied_voxels(keys, dims, cfg, None)
    assert np.array_equal(occ_d, occ_s) and np.array_equal(ok_d, ok_s)
    strides = np.array([dims[1] * dims[2], dims[2], 1])
    occupied = set(occ_s.tolist())
    counts = {k: int((keys == k).sum()) for k in occupied}
    brute = [counts[k] >= 2 and sum(int(k + o) in occupied for o in _OFFSETS @ strides) >= 4 for k in occ_s]
    assert np.array_equal(ok_s, np.array(brute)) and 0 < ok_s.sum() < len(ok_s)


def _owner_points_reference(depth, conf, K, T, images, lo, hi, G, index, cfg):
    """The per-point einsum formulation owner_points replaced (kept here as the oracle)."""
    thr = fusion_threshold(conf, cfg)
    c, d = conf[lo:hi], depth[lo:hi]
    eligible = (c >= thr) & (c > cfg.min_conf) & np.isfinite(d) & (d > 0)
    picked = sample_eligible(eligible, int(round(cfg.sample_ratio * eligible.sum())), block_rng(cfg, index))
    v, r, col = np.unravel_index(picked, eligible.shape)
    v = v + lo
    Kinv = np.linalg.inv(np.asarray(K, dtype=np.float64))[v]
    pix = np.stack([col, r, np.ones_like(col)], axis=1).astype(np.float64)
    X_cam = np.einsum("mij,mj->mi", Kinv, pix) * depth[v, r, col].astype(np.float64)[:, None]
    X = np.einsum("mij,mj->mi", T[v][:, :3, :3], X_cam) + T[v][:, :3, 3]
    return G.apply(X).astype(np.float32), images[v, r, col]


def test_owner_points_match_the_einsum_formulation():
    rng = np.random.default_rng(2)
    N, h, w = 6, 20, 30
    depth = rng.uniform(0.5, 5, (N, h, w)).astype(np.float32)
    depth[0, :3] = np.nan
    depth[1, 4:6] = -1
    conf = rng.uniform(0, 3, (N, h, w)).astype(np.float32)
    K = np.tile(np.array([[25.0, 0, 14.5], [0, 24.0, 9.5], [0, 0, 1]]), (N, 1, 1)) + rng.normal(0, 0.1, (N, 3, 3))
    K[:, 2] = [0, 0, 1]
    R = np.linalg.qr(rng.normal(size=(N, 3, 3)))[0]
    T = np.tile(np.eye(4), (N, 1, 1))
    T[:, :3, :3], T[:, :3, 3] = R, rng.normal(size=(N, 3))
    images = rng.integers(0, 255, (N, h, w, 3), dtype=np.uint8)
    G = Sim3(1.3, np.linalg.qr(rng.normal(size=(3, 3)))[0], rng.normal(size=3))
    for cfg in (FusionConfig(sample_ratio=0.3), FusionConfig(sample_ratio=0.3, conf_threshold_coef=0.0),
                FusionConfig(sample_ratio=0.1)):  # a permutation (> DRAW_MAX_RATIO), and draws
        pts, cols = owner_points(depth, conf, K, T, images, range(1, 5), G, 7, cfg)
        ref_pts, ref_cols = _owner_points_reference(depth, conf, K, T, images, 1, 5, G, 7, cfg)
        assert len(pts) > 50 and pts.shape == ref_pts.shape and np.array_equal(cols, ref_cols)  # same pixels
        np.testing.assert_allclose(pts, ref_pts, rtol=1e-6, atol=1e-6)


def test_weighted_sim3_recovers_a_known_similarity_and_its_residuals():
    rng = np.random.default_rng(3)
    R_true = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    R_true *= np.sign(np.linalg.det(R_true))
    t_true = np.array([2.0, -1.0, 0.5])
    src = rng.normal(size=(500, 3))
    dst = 1.7 * src @ R_true.T + t_true
    w = rng.random(500)
    S = weighted_sim3(src, dst, w)  # noise-free: the exact answer, whatever the weights
    assert abs(S.s - 1.7) < 1e-12
    np.testing.assert_allclose(S.R, R_true, atol=1e-12)
    np.testing.assert_allclose(S.t, t_true, atol=1e-12)
    noisy = dst + 0.01 * rng.normal(size=dst.shape)
    S = weighted_sim3(src, noisy, w)
    # rms_ratio scale (the authors' code): sqrt of the ratio of weighted spreads about the weighted centroids
    wn = w / w.sum()
    spread = lambda x: wn @ ((x - wn @ x) ** 2).sum(axis=1)  # noqa: E731
    assert abs(S.s - np.sqrt(spread(noisy) / spread(src))) < 1e-12
    assert abs(S.s - 1.7) < 1e-3 and np.degrees(np.arccos(np.clip((np.trace(S.R.T @ R_true) - 1) / 2, -1, 1))) < 0.1
    np.testing.assert_allclose(S.R @ S.R.T, np.eye(3), atol=1e-12)
    expected = np.linalg.norm(noisy - S.apply(src), axis=1)
    np.testing.assert_allclose(_residuals(S, np.ascontiguousarray(src.T), np.ascontiguousarray(noisy.T)), expected,
                               rtol=1e-12, atol=1e-14)


def test_huber_energy_equals_the_where_formula():
    rng = np.random.default_rng(8)
    r = np.abs(rng.normal(0, 0.1, 5000))
    r[::97] = np.nan
    wn = rng.random(5000)
    wn /= wn.sum()
    for delta in (0.05, 0.1, 1.0):
        ref = float(wn @ np.where(r <= delta, 0.5 * r * r, delta * (r - 0.5 * delta)))
        assert np.isnan(_huber_energy(r, wn, delta)) and np.isnan(ref)
        ok = ~np.isnan(r)
        ref = float(wn[ok] @ np.where(r[ok] <= delta, 0.5 * r[ok] * r[ok], delta * (r[ok] - 0.5 * delta)))
        assert _huber_energy(r[ok], wn[ok], delta) == ref  # the same elementwise values and dot
