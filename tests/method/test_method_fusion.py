"""Owner-point fusion, seeded sampling, occupancy cleanup and streaming finalize."""
from dataclasses import replace

import numpy as np
import pytest

from rigor.config.stages import FusionConfig
from rigor.geometry.camera import backproject_depth, intrinsics_from_hfov
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import rot_z
from rigor.method.blocks import make_blocks
from rigor.method.fuse.cleanup import occupancy_cleanup, occupancy_cleanup_with_stats
from rigor.method.fuse.fusion import StreamingFusion, fusion_threshold, owned_local, owner_points, sample_eligible

H, W = 6, 8


def block_arrays(n, seed=0, conf=None):
    rng = np.random.default_rng(seed)
    depth = rng.uniform(1, 5, (n, H, W)).astype(np.float32)
    conf = rng.uniform(0, 2, (n, H, W)).astype(np.float32) if conf is None else conf
    K = np.repeat(intrinsics_from_hfov(W, H, 90.0)[None], n, axis=0)
    T = np.repeat(np.eye(4)[None], n, axis=0)
    T[:, :3, 3] = rng.normal(size=(n, 3))
    images = rng.integers(0, 255, (n, H, W, 3), dtype=np.uint8)
    return depth, conf, K, T, images


def test_threshold_over_the_whole_block_and_owned_views_only():
    cfg = FusionConfig(sample_ratio=1.0)
    conf = np.zeros((4, H, W), np.float32)
    conf[0] = 1.0  # owned view
    conf[2:] = 5.0  # not owned, but raises the block mean: mean = (1 + 10) / 4 = 2.75
    depth, _, K, T, images = block_arrays(4, conf=conf)
    assert fusion_threshold(conf, cfg) == pytest.approx(0.75 * 2.75)
    pts, _ = owner_points(depth, conf, K, T, images, range(0, 2), Sim3.identity(), 0, cfg)
    assert len(pts) == 0  # 1.0 < 2.06: nothing from the owned views passes the block threshold
    pts, _ = owner_points(depth, conf, K, T, images, range(0, 2), Sim3.identity(), 0,
                          FusionConfig(sample_ratio=1.0, conf_threshold_coef=0.3))
    assert len(pts) == H * W  # only view 0 (view 1 has conf 0 <= min_conf)


def test_back_projection_matches_geometry_and_G():
    cfg = FusionConfig(sample_ratio=1.0, conf_threshold_coef=0.0)
    depth, _, K, T, images = block_arrays(2)
    conf = np.ones((2, H, W), np.float32)
    G = Sim3(1.3, rot_z(0.4), np.array([1.0, -2.0, 0.5]))
    pts, cols = owner_points(depth, conf, K, T, images, (1, 2), G, 3, cfg)
    want = G.apply(backproject_depth(depth[1].astype(np.float64), K[1], T[1]).reshape(-1, 3))
    np.testing.assert_allclose(pts, want, rtol=1e-6, atol=1e-5)
    np.testing.assert_array_equal(cols, images[1].reshape(-1, 3))


def test_no_view_is_fused_twice():
    n_views = 4 * 13
    blocks = make_blocks(n_views, 16, 8)
    cfg = FusionConfig(sample_ratio=1.0, conf_threshold_coef=0.0)
    seen = []
    for b in blocks:
        depth, conf, K, T, _ = block_arrays(b.n_views, seed=b.index)
        images = np.zeros((b.n_views, H, W, 3), np.uint8)
        images[..., 0] = np.arange(b.start, b.stop)[:, None, None]  # colour = global view id
        _, cols = owner_points(depth, conf + 1, K, T, images, owned_local(b), Sim3.identity(), b.index, cfg)
        seen.append(cols[:, 0])
    ids, counts = np.unique(np.concatenate(seen), return_counts=True)
    assert list(ids) == list(range(n_views)) and set(counts) == {H * W}


def test_sampling_is_deterministic_and_seed_dependent():
    depth, conf, K, T, images = block_arrays(4)
    run = lambda cfg, k: owner_points(depth, conf, K, T, images, range(4), Sim3.identity(), k, cfg)[0]
    cfg = FusionConfig(sample_ratio=0.3)
    a, b = run(cfg, 5), run(cfg, 5)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, run(cfg, 6))
    assert not np.array_equal(a, run(FusionConfig(sample_ratio=0.3, seed=1), 5))
    n_elig = int(((conf >= fusion_threshold(conf, cfg)) & (conf > cfg.min_conf)).sum())
    assert len(a) == round(0.3 * n_elig)


@pytest.mark.parametrize("n_keep", [0, 1, 40, 150, 600])  # draws up to 25 % of the eligible, then a permutation
def test_sample_eligible_is_a_uniform_subset_of_the_eligible_pixels(n_keep):
    rng = np.random.default_rng(4)
    mask = rng.random((3, 20, 30)) < 0.6
    n = int(mask.sum())
    hits = np.zeros(mask.size)
    for seed in range(300):
        pick = sample_eligible(mask, n_keep, np.random.default_rng(seed))
        assert len(pick) == n_keep and np.all(np.diff(pick) > 0)  # exact count, distinct, sorted
        assert mask.reshape(-1)[pick].all()
        hits[pick] += 1
    np.testing.assert_array_equal(sample_eligible(mask, n_keep, np.random.default_rng(9)),
                                  sample_eligible(mask, n_keep, np.random.default_rng(9)))
    if n_keep:  # every eligible pixel about equally often: 300 k / n expected, binomial spread
        p = n_keep / n
        expected, sd = 300 * p, np.sqrt(300 * p * (1 - p))
        assert np.all(hits[~mask.reshape(-1)] == 0)
        assert abs(hits[mask.reshape(-1)].mean() - expected) < 1e-9
        assert np.abs(hits[mask.reshape(-1)] - expected).max() < 5 * sd + 1
        assert hits[mask.reshape(-1)].std() < 1.3 * sd
    with pytest.raises(ValueError):
        sample_eligible(mask, n + 1, rng)


def test_cleanup_keeps_dense_cluster_and_removes_isolated_points():
    rng = np.random.default_rng(0)
    dense = rng.uniform(0, 0.5, (20000, 3))  # ~20 points per 5 cm voxel
    isolated = np.array([[5.0, 5.0, 5.0], [-3.0, 2.0, 1.0], [5.01, 5.01, 5.01]])  # a 2-point voxel alone
    pts = np.concatenate([dense, isolated, [[np.nan, 0, 0]]])
    keep = occupancy_cleanup(pts, None, FusionConfig())
    assert keep[:20000].all() and not keep[20000:].any()


def test_26_neighbourhood_rule_by_hand():
    cfg = FusionConfig()  # 5 cm voxels, >= 2 points, >= 3 occupied voxels in 3x3x3 incl. itself
    c = lambda i, j, k: (np.array([i, j, k]) + 0.5) * 0.05  # centre of voxel (i, j, k)
    pts = [c(0, 0, 0), c(0, 0, 0),           # A: 2 points
           c(1, 1, 1), c(1, 1, 1),           # B: 2 points, diagonal (corner) neighbour of A
           c(1, 0, 0),                       # C: 1 point: counts as occupied for A, B; too few itself
           c(10, 0, 0), c(10, 0, 0),         # D: 2 points, neighbour E only -> 2 voxels: removed
           c(11, 0, 0), c(11, 0, 0),         # E
           c(20, 0, 0), c(20, 0, 0), c(22, 0, 0)]  # F: neighbour 2 voxels away does not count
    keep = occupancy_cleanup(np.array(pts), None, cfg)
    assert keep.tolist() == [True, True, True, True, False, False, False, False, False, False, False, False]
    keep18, stats = occupancy_cleanup_with_stats(np.array(pts), None, FusionConfig(cleanup_min_neighbors=2))
    assert keep18[5:9].all() and stats.voxels_input == 7 and stats.n_kept == int(keep18.sum())


def test_streaming_fusion_writes_the_cleaned_cloud(tmp_path):
    cfg = FusionConfig()
    rng = np.random.default_rng(1)
    sf = StreamingFusion(tmp_path / "tmp")
    chunks = [rng.uniform(0, 0.4, (2000, 3)).astype(np.float32) for _ in range(3)]
    for p in chunks:
        sf.add(p, rng.integers(0, 255, p.shape, dtype=np.uint8))
    sf.add(np.array([[9.0, 9.0, 9.0]], np.float32), np.zeros((1, 3), np.uint8))
    pts, cols, stats = sf.finalize(cfg)
    assert stats.n_input == 6001 and stats.n_kept == 6000 == len(pts) and stats.n_blocks == 4
    np.testing.assert_allclose(np.sort(pts[:, 0]), np.sort(np.concatenate(chunks)[:, 0]), atol=1e-7)
    assert cols.dtype == np.uint8 and not (tmp_path / "tmp" / "points.raw").exists()


def test_streaming_in_chunks_equals_in_memory_cleanup(tmp_path, monkeypatch):
    import rigor.method.fuse.fusion as fusion
    monkeypatch.setattr(fusion, "CHUNK_POINTS", 700)
    cfg = FusionConfig()
    rng = np.random.default_rng(2)
    pts = np.concatenate([rng.uniform(0, 0.3, (3000, 3)), rng.uniform(-5, 5, (300, 3))]).astype(np.float32)
    pts[17] = np.nan
    cols = rng.integers(0, 255, pts.shape, dtype=np.uint8)
    sf = StreamingFusion(tmp_path / "t")
    for a in range(0, len(pts), 1000):
        sf.add(pts[a:a + 1000], cols[a:a + 1000])
    got, got_cols, stats = sf.finalize(cfg)
    keep, ref = occupancy_cleanup_with_stats(pts, cols, cfg)
    np.testing.assert_array_equal(got.astype(np.float32), pts[keep])
    np.testing.assert_array_equal(got_cols, cols[keep])
    assert stats.n_blocks == 4 and replace(stats, n_blocks=None) == ref
