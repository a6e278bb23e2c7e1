"""Sequential block alignment (rigor/method/align.py; the authors' code)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rigor.config.stages import AlignConfig
from rigor.core.prediction import BlockPrediction
from rigor.geometry.camera import backproject_depth, intrinsics_from_hfov
from rigor.geometry.poses import pose_from_rt
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import rotation_angle_deg, so3_exp
from rigor.method.align import align_blocks, block_correspondences, pose_sim3
from rigor.method.blocks import make_blocks
from rigor.method.sim3_fit import AlignmentError, irls_sim3, weighted_sim3

H, W = 24, 36
S_TRUE = Sim3(1.17, so3_exp([0.2, -0.4, 0.3]), np.array([0.8, -1.5, 2.0]))


def _scene(seed: int = 0, n_views: int = 48):
    """World-frame poses (n, 4, 4), z-depths (n, H, W) and K of a random walk of panoramas."""
    rng = np.random.default_rng(seed)
    T = np.stack([pose_from_rt(so3_exp(rng.normal(0, 1.0, 3)), rng.normal(0, 2.0, 3)) for _ in range(n_views)])
    u = np.linspace(0, 1, W)[None, None, :]
    v = np.linspace(0, 1, H)[None, :, None]
    a = rng.uniform(1.0, 4.0, (n_views, 1, 1))
    depth = a + 0.8 * np.sin(3 * u + rng.uniform(0, 6, (n_views, 1, 1))) * np.cos(2 * v)
    return T, depth, intrinsics_from_hfov(W, H, 95.0)


def _prediction(T_world, depth, K, S_world_block: Sim3, rng, noise=0.0):
    """The prediction of a block whose frame is mapped into the world by ``S_world_block``."""
    n = len(T_world)
    S_block_world = S_world_block.inverse()
    d = depth * S_block_world.s * (1.0 + noise * rng.standard_normal(depth.shape))
    conf = rng.uniform(0.5, 3.0, depth.shape)
    return BlockPrediction(d.astype(np.float32), conf.astype(np.float32), np.stack([K] * n),
                           S_block_world.apply_pose(T_world), np.zeros(depth.shape + (3,), np.uint8))


def _pair(noise=0.01, seed=0):
    """Blocks [0,32) (frame = world) and [16,48) (frame mapped into world by S_TRUE); S_prev_next = S_TRUE."""
    rng = np.random.default_rng(seed + 1)
    T, depth, K = _scene(seed)
    prev, nxt = make_blocks(48)
    p = _prediction(T[prev.start:prev.stop], depth[prev.start:prev.stop], K, Sim3.identity(), rng, noise)
    q = _prediction(T[nxt.start:nxt.stop], depth[nxt.start:nxt.stop], K, S_TRUE, rng, noise)
    # Views that are not shared must not influence the fit: make them garbage.
    p.depth[:16] = 100.0
    q.depth[16:] = 0.01
    return p, prev, q, nxt


def _replace(pred: BlockPrediction, **kw) -> BlockPrediction:
    fields = dict(depth=pred.depth, conf=pred.conf, K=pred.K, T_block_cam=pred.T_block_cam, images=pred.images)
    fields.update(kw)
    return BlockPrediction(**fields)


def _assert_close(S: Sim3, ref: Sim3, s_rel=2e-3, rot_deg=0.1, t_m=0.01):
    assert abs(S.s / ref.s - 1) < s_rel
    assert np.degrees(np.linalg.norm(S.R - ref.R, ord=2)) < rot_deg  # ~ angle for small angles, exact near 0
    assert np.linalg.norm(S.t - ref.t) < t_m


def test_alignment_recovers_known_sim3_from_noisy_shared_views():
    p, prev, q, nxt = _pair(noise=0.01)
    res = align_blocks(p, prev, q, nxt, AlignConfig())
    assert res.ok and res.method == "points" and res.reason == ""
    assert res.n_points > 5000 and 1 <= res.iterations <= 5
    _assert_close(res.S, S_TRUE)
    assert 0 < res.mean_error_m < 0.05  # 1 % depth noise on ~2.5 m depths, on both sides


def test_correspondences_are_the_same_pixels_in_both_frames():
    p, prev, q, nxt = _pair(noise=0.0)
    src, dst, w = block_correspondences(p, prev, q, nxt, AlignConfig(max_points=0))
    assert src.shape == dst.shape == (16 * H * W, 3) and w.shape == (16 * H * W,)
    np.testing.assert_allclose(S_TRUE.apply(src), dst, atol=1e-4)  # float32 depths
    # Same back-projection as the geometry core, view-major and row-major.
    ref = np.concatenate([backproject_depth(q.depth[i], q.K[i], q.T_block_cam[i]).reshape(-1, 3)
                          for i in range(16)])
    np.testing.assert_allclose(src, ref, atol=1e-9)
    np.testing.assert_allclose(w, np.sqrt(p.conf[16:].astype(float) * q.conf[:16].astype(float)).ravel())


def test_confidence_threshold_and_subsample():
    p, prev, q, nxt = _pair(noise=0.0)
    conf = q.conf.copy()
    conf[:16, :, : W // 2] = 0.01  # below 0.1 x median on the left half of every shared view
    q2 = _replace(q, conf=conf)
    src, _, _ = block_correspondences(p, prev, q2, nxt, AlignConfig(max_points=0))
    assert len(src) == 16 * H * (W - W // 2)
    src_all, _, _ = block_correspondences(p, prev, q, nxt, AlignConfig(max_points=0))
    src_sub, _, _ = block_correspondences(p, prev, q, nxt, AlignConfig(max_points=1000))
    assert len(src_sub) == 1000
    n_rows = -(-2000 // W)  # the examined sample: evenly spaced whole rows, deterministic
    rows = (np.arange(n_rows) * 16 * H) // n_rows
    idx = (rows[:, None] * W + np.arange(W)).ravel()
    np.testing.assert_array_equal(src_sub, src_all[idx[(np.arange(1000) * len(idx)) // 1000]])
    # With a third of every view invalid, 2/3 of the ~2000 examined pixels are used, thinned to 1000.
    conf[:16, :, W // 3:] = q.conf[:16, :, W // 3:]
    src_part, _, _ = block_correspondences(p, prev, _replace(q, conf=conf), nxt, AlignConfig(max_points=1000))
    assert len(src_part) == 1000
    full, _, _ = block_correspondences(p, prev, _replace(q, conf=conf), nxt, AlignConfig(max_points=0))
    assert len(full) == 16 * H * (W - W // 3)
    assert all(np.isin(src_part[:, i], full[:, i]).all() for i in range(3))  # only used pixels


def test_irls_resists_gross_outliers():
    p, prev, q, nxt = _pair(noise=0.005, seed=3)
    rng = np.random.default_rng(7)
    depth = q.depth.copy()
    bad = rng.random(depth.shape) < 0.15
    depth[bad] *= 2.5
    q2 = _replace(q, depth=depth)
    init = align_blocks(p, prev, q2, nxt, AlignConfig(max_iters=0))
    robust = align_blocks(p, prev, q2, nxt, AlignConfig(max_iters=20))
    err = lambda r: abs(r.S.s / S_TRUE.s - 1) + np.linalg.norm(r.S.t - S_TRUE.t)  # noqa: E731
    assert init.iterations == 0 and robust.iterations >= 2
    assert err(robust) < 0.5 * err(init)
    assert rotation_angle_deg(robust.S.R, S_TRUE.R) < rotation_angle_deg(init.S.R, S_TRUE.R)


@pytest.mark.parametrize("estimator", ["rms_ratio", "umeyama"])
def test_weighted_sim3_exact_on_clean_data(estimator):
    rng = np.random.default_rng(1)
    src = rng.normal(0, 2, (500, 3))
    w = rng.uniform(0.1, 1, 500)
    S = weighted_sim3(src, S_TRUE.apply(src), w, estimator)
    assert abs(S.s - S_TRUE.s) < 1e-10
    np.testing.assert_allclose(S.R, S_TRUE.R, atol=1e-10)
    np.testing.assert_allclose(S.t, S_TRUE.t, atol=1e-9)


def test_scale_estimators_on_noisy_data():
    """Both predictions are noisy in their own units: the rms ratio is unbiased, Umeyama shrinks."""
    rng = np.random.default_rng(2)
    X = rng.normal(0, 1.0, (20000, 3))
    src = X + 0.3 * rng.standard_normal(X.shape)
    dst = S_TRUE.apply(X + 0.3 * rng.standard_normal(X.shape))
    w = np.ones(len(X))
    s_rms = weighted_sim3(src, dst, w, "rms_ratio").s
    s_ume = weighted_sim3(src, dst, w, "umeyama").s
    assert abs(s_rms / S_TRUE.s - 1) < 0.01
    assert s_ume / S_TRUE.s < 0.95  # shrunk by ~ var / (var + noise var) = 1 / 1.09
    # Symmetry: fitting the other way gives exactly the inverse scale with the rms ratio, not with Umeyama.
    assert abs(weighted_sim3(dst, src, w, "rms_ratio").s * s_rms - 1) < 1e-12
    assert weighted_sim3(dst, src, w, "umeyama").s * s_ume < 0.9


def test_degenerate_fits_raise_alignment_error():
    pts = np.zeros((10, 3))
    with pytest.raises(AlignmentError):
        weighted_sim3(pts, pts, np.ones(10))
    with pytest.raises(AlignmentError):
        weighted_sim3(np.eye(3), np.eye(3), np.zeros(3))
    with pytest.raises(AlignmentError):
        irls_sim3(np.eye(3)[:2], np.eye(3)[:2], np.ones(2), AlignConfig())


def test_pose_fallback_when_confidence_is_empty():
    p, prev, q, nxt = _pair(noise=0.01)
    conf = q.conf.copy()
    conf[:16] = 0.0
    res = align_blocks(p, prev, _replace(q, conf=conf), nxt, AlignConfig())
    assert res.method == "poses" and not res.ok and "valid shared pixels" in res.reason
    _assert_close(res.S, S_TRUE, s_rel=1e-9, rot_deg=1e-6, t_m=1e-9)  # the poses are exact


@pytest.mark.parametrize("corrupt", ["nan_depth", "inf_conf_nan_depth", "other_size", "too_short"])
def test_bad_points_fall_back_to_poses_without_raising(corrupt):
    p, prev, q, nxt = _pair(noise=0.01)
    if corrupt == "nan_depth":
        q2 = _replace(q, depth=np.full_like(q.depth, np.nan))
    elif corrupt == "inf_conf_nan_depth":
        q2 = _replace(q, depth=np.where(q.conf > 1, np.nan, q.depth).astype(np.float32),
                      conf=np.where(q.conf > 1, np.inf, 0.0).astype(np.float32))
    elif corrupt == "other_size":
        q2 = _replace(q, depth=q.depth[:, :-1], conf=q.conf[:, :-1], images=q.images[:, :-1])
    else:
        q2 = _replace(q, depth=q.depth[:8], conf=q.conf[:8], K=q.K, T_block_cam=q.T_block_cam)
    res = align_blocks(p, prev, q2, nxt, AlignConfig())
    assert res.method == "poses" and not res.ok and res.reason
    _assert_close(res.S, S_TRUE, s_rel=1e-6, rot_deg=1e-4, t_m=1e-6)


def test_identity_when_nothing_is_usable():
    p, prev, q, nxt = _pair()
    T = q.T_block_cam.copy()
    T[:] = np.nan
    q2 = _replace(q, T_block_cam=T, conf=np.zeros_like(q.conf))
    res = align_blocks(p, prev, q2, nxt, AlignConfig())
    assert res.method == "identity" and not res.ok and "identity" in res.reason
    assert res.S.s == 1.0 and np.array_equal(res.S.R, np.eye(3))
    doc = json.loads(json.dumps(res.to_json(), allow_nan=False))
    assert doc["mean_error_m"] is None and doc["method"] == "identity"


def test_pose_sim3_handles_a_straight_walk():
    # Collinear camera centres: a centre-only fit cannot fix the roll about the line; rotations can.
    T = np.stack([pose_from_rt(so3_exp([0, 0.1 * i, 0]), [0.5 * i, 0, 0]) for i in range(8)])
    S = pose_sim3(T, S_TRUE.inverse().apply_pose(T))
    _assert_close(S, S_TRUE, s_rel=1e-12, rot_deg=1e-6, t_m=1e-9)
    assert pose_sim3(T[:1], T[:1]).s == 1.0  # one camera: no scale information


def test_alignment_is_deterministic_and_pure():
    p, prev, q, nxt = _pair()
    before = [a.copy() for a in (q.depth, q.conf, q.T_block_cam)]
    a = align_blocks(p, prev, q, nxt, AlignConfig())
    b = align_blocks(p, prev, q, nxt, AlignConfig())
    assert a.to_json() == b.to_json()
    for x, y in zip(before, (q.depth, q.conf, q.T_block_cam)):
        np.testing.assert_array_equal(x, y)
    json.dumps(a.to_json(), allow_nan=False)


def test_irls_keeps_its_last_improving_refit():
    """The reference discards the final refit when it stops; we keep the lowest-energy iterate."""
    rng = np.random.default_rng(5)
    src = rng.normal(0, 1.5, (3000, 3))
    dst = S_TRUE.apply(src) + 0.02 * rng.standard_normal(src.shape)
    dst[:300] += rng.normal(0, 1.0, (300, 3))  # 10 % gross outliers
    w = rng.uniform(0.5, 1.0, len(src))
    cfg = AlignConfig(max_iters=1)
    S0 = weighted_sim3(src, dst, w)
    r0 = np.linalg.norm(dst - S0.apply(src), axis=1)
    h0 = np.where(r0 <= cfg.huber_delta_m, 1.0, cfg.huber_delta_m / r0)
    S1 = weighted_sim3(src, dst, w * h0)
    res = irls_sim3(src, dst, w, cfg)
    assert res.iterations == 1 and res.S.s == pytest.approx(S1.s, abs=1e-12)
    np.testing.assert_allclose(res.S.t, S1.t, atol=1e-12)
    assert abs(S1.s / S_TRUE.s - 1) < abs(S0.s / S_TRUE.s - 1)
    exact = irls_sim3(src[300:], S_TRUE.apply(src[300:]), w[300:], AlignConfig(max_iters=50))
    assert exact.iterations < 50 and exact.mean_error_m < 1e-9  # stops early on converged data

