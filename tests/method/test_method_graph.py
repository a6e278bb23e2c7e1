"""Sim(3) pose graph: gtsam conversion, edge convention, drift correction, fix_scale."""
import gtsam
import numpy as np
import pytest

from rigor.config.stages import GraphConfig
from rigor.errors import RigorError
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import rot_z, so3_exp
from rigor.method.graph import LoopEdge, chain, optimize_pose_graph, sim3_from_gtsam, sim3_to_gtsam


def random_sim3(rng, scale_range=(0.5, 2.0)):
    return Sim3(float(rng.uniform(*scale_range)), so3_exp(rng.normal(size=3)), rng.normal(size=3) * 3)


def close(A: Sim3, B: Sim3, tol=1e-9):
    return abs(A.s - B.s) < tol and np.allclose(A.R, B.R, atol=tol) and np.allclose(A.t, B.t, atol=tol)


def test_gtsam_round_trip_and_same_map():
    rng = np.random.default_rng(0)
    for _ in range(20):
        S = random_sim3(rng)
        g = sim3_to_gtsam(S)
        p = rng.normal(size=3)
        np.testing.assert_allclose(g.transformFrom(p), S.apply(p), atol=1e-12)
        assert close(sim3_from_gtsam(g), S, 1e-12)
        M = g.matrix()  # gtsam: [[R, t/s], [0, 1/s]]
        assert M[3, 3] == pytest.approx(1 / S.s)


def test_gtsam_composition_matches_ours():
    rng = np.random.default_rng(1)
    A, B = random_sim3(rng), random_sim3(rng)
    assert close(sim3_from_gtsam(sim3_to_gtsam(A) * sim3_to_gtsam(B)), A @ B, 1e-10)
    assert close(sim3_from_gtsam(sim3_to_gtsam(A).between(sim3_to_gtsam(B))), A.inverse() @ B, 1e-10)


def test_between_factor_convention_zero_at_consistent_edges():
    """Between(X_j, X_i, Z) is zero iff G_i = G_j Z (Z maps block i into block j)."""
    rng = np.random.default_rng(2)
    Gj, Z = random_sim3(rng), random_sim3(rng)
    Gi = Gj @ Z
    f = gtsam.BetweenFactorSimilarity3(1, 0, sim3_to_gtsam(Z), gtsam.noiseModel.Isotropic.Sigma(7, 1.0))
    v = gtsam.Values()
    v.insert(1, sim3_to_gtsam(Gj))
    v.insert(0, sim3_to_gtsam(Gi))
    assert f.error(v) < 1e-18
    v.update(0, sim3_to_gtsam(Gi @ Sim3(1.01, np.eye(3), np.zeros(3))))
    assert f.error(v) > 1e-6


def ring(K=24, radius=10.0):
    """Ground-truth block -> world transforms around a circle, heading along the tangent, scale 1."""
    G = []
    for k in range(K):
        a = 2 * np.pi * k / K
        G.append(Sim3(1.0, rot_z(a), np.array([radius * np.cos(a), radius * np.sin(a), 0.0])))
    return [G[0].inverse() @ g for g in G]  # the gauge: block 0 is the world


def drifted_ring(K=24, scale_drift=0.015, yaw_drift_deg=1.0):
    gt = ring(K)
    seq = []
    for k in range(1, K):
        true = gt[k - 1].inverse() @ gt[k]
        noise = Sim3(1.0 + scale_drift, rot_z(np.radians(yaw_drift_deg)), np.zeros(3))
        seq.append(true @ noise)
    loop = LoopEdge(K - 1, 0, gt[0].inverse() @ gt[K - 1])  # accurate: maps block K-1 into block 0
    return gt, seq, loop


def pos_err(G, gt):
    return np.mean([np.linalg.norm(g.t - h.t) for g, h in zip(G, gt)])


def test_ring_with_drift_is_corrected_by_one_loop():
    gt, seq, loop = drifted_ring()
    before = pos_err(chain(seq), gt)
    res = optimize_pose_graph(seq, [loop], GraphConfig())
    after = pos_err(res.G, gt)
    assert before > 2.5 and after < before / 10
    assert res.iterations > 0 and res.error_after < res.error_before
    assert close(res.G[0], Sim3.identity(), 1e-12)
    # scale drift redistributed: the chain ends at 1.015^23 ~ 1.41, the graph near 1
    assert chain(seq)[-1].s > 1.35 and abs(np.log(res.G[-1].s)) < 0.1
    loop_res = [r for r in res.edge_residuals if r["kind"] == "loop"][0]
    assert loop_res["trans"] < 1.0 and len(res.edge_residuals) == len(seq) + 1
    assert res.to_json()["iterations"] == res.iterations


def test_fix_scale_keeps_the_chain_scales():
    gt, seq, loop = drifted_ring()
    res = optimize_pose_graph(seq, [loop], GraphConfig(fix_scale=True))
    np.testing.assert_allclose([g.s for g in res.G], [g.s for g in chain(seq)], rtol=1e-5)
    assert pos_err(res.G, gt) < pos_err(chain(seq), gt)


def test_no_loops_returns_the_chain():
    _, seq, _ = drifted_ring(K=6)
    res = optimize_pose_graph(seq, [], GraphConfig())
    assert res.iterations == 0 and all(close(a, b) for a, b in zip(res.G, chain(seq)))
    assert all(r["trans"] < 1e-9 for r in res.edge_residuals)


def test_robust_kernel_limits_a_wrong_loop():
    gt, seq, good = drifted_ring()
    bad = LoopEdge(12, 3, Sim3(1.0, np.eye(3), np.array([30.0, 0, 0])))
    plain = optimize_pose_graph(seq, [good, bad], GraphConfig())
    robust = optimize_pose_graph(seq, [good, bad], GraphConfig(robust_loss="cauchy", robust_k=0.5))
    assert pos_err(robust.G, gt) < pos_err(plain.G, gt)


def test_bad_edges_raise():
    _, seq, _ = drifted_ring(K=4)
    with pytest.raises(RigorError):
        optimize_pose_graph(seq, [LoopEdge(0, 7, Sim3.identity())], GraphConfig())
    with pytest.raises(RigorError):
        optimize_pose_graph(seq, [LoopEdge(0, 2, Sim3.identity(), weight=0.0)], GraphConfig())
