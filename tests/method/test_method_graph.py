"""Sim(3) pose graph: gtsam conversion and edge convention, the reference graph, and issue 15's robust graph
(information weights, loop consistency, pruning) on synthetic walks."""
import gtsam
import numpy as np
import pytest
from graph_walks import ate, false_loop_Z, noisy_sequential, rectangle_walk, relative, true_loop_Z

from rigor.config import load_config
from rigor.config.stages import GraphConfig
from rigor.errors import RigorError
from rigor.geometry.sim3 import Sim3, umeyama
from rigor.geometry.so3 import rot_z, so3_exp
from rigor.method.graph import LoopEdge, chain, optimize_pose_graph, sim3_from_gtsam, sim3_to_gtsam

# The reference's graph (reference §8): unit weights, no kernel, no consistency, no pruning.
REFERENCE = GraphConfig(weights="unit", robust_loss="none", consistency=False, prune=False)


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


def test_reference_graph_corrects_a_drifted_ring_with_one_loop():
    gt, seq, loop = drifted_ring()
    before = pos_err(chain(seq), gt)
    res = optimize_pose_graph(seq, [loop], REFERENCE)
    after = pos_err(res.G, gt)
    assert before > 2.5 and after < before / 10
    assert res.iterations > 0 and res.error_after < res.error_before
    assert close(res.G[0], Sim3.identity(), 1e-12)
    # scale drift redistributed: the chain ends at 1.015^23 ~ 1.41, the graph near 1
    assert chain(seq)[-1].s > 1.35 and abs(np.log(res.G[-1].s)) < 0.1
    loop_res = [r for r in res.edge_residuals if r["kind"] == "loop"][0]
    assert loop_res["trans"] < 1.0 and len(res.edge_residuals) == len(seq) + 1
    assert res.to_json()["iterations"] == res.iterations
    assert res.loops[0].kept and res.loops[0].reason == "kept"


def test_fix_scale_keeps_the_chain_scales():
    gt, seq, loop = drifted_ring()
    res = optimize_pose_graph(seq, [loop], REFERENCE.model_copy(update={"fix_scale": True}))
    np.testing.assert_allclose([g.s for g in res.G], [g.s for g in chain(seq)], rtol=1e-5)
    assert pos_err(res.G, gt) < pos_err(chain(seq), gt)


def test_metric_scale_priors_give_the_walk_the_blocks_average_scale():
    """Every block metric up to its own scale error m_k (2 %, block 0's 4 %): the reference gauge gives the
    loop-closed walk block 0's scale; with metric priors it takes the blocks' average (error ~2 %/sqrt(40))."""
    gt = rectangle_walk(40)
    m = np.exp(np.random.default_rng(4).normal(0, 0.02, 40))
    m[0] = np.exp(0.04)

    def D(s):
        return Sim3(float(s), np.eye(3), np.zeros(3))

    seq = [D(m[k - 1]) @ relative(gt, k - 1, k) @ D(1 / m[k]) for k in range(1, 40)]
    loop = LoopEdge(30, 1, D(m[1]) @ relative(gt, 1, 30) @ D(1 / m[30]))
    plain = optimize_pose_graph(seq, [loop], GraphConfig())
    metric = optimize_pose_graph(seq, [loop], GraphConfig(scale_prior_sigma_log=0.02))
    P = {name: np.array([g.t for g in r.G]) for name, r in (("plain", plain), ("metric", metric))}
    ref = np.array([g.t for g in gt])
    scale = {name: umeyama(ref, p).s for name, p in P.items()}  # size of the estimate over the truth
    assert plain.G[0].s == 1.0 and scale["plain"] == pytest.approx(m[0], rel=2e-3)
    assert abs(np.log(scale["metric"])) < 0.01 and metric.G[0].s < 1
    assert np.allclose(metric.G[0].R, np.eye(3)) and np.allclose(metric.G[0].t, 0)
    assert ate(metric.G, gt, with_scale=False) < 0.5 * ate(plain.G, gt, with_scale=False)


def test_the_scale_gauge_acts_without_loops():
    """No loop: the gauge still gives the walk the blocks' mean scale (the chain alone has block 0's +4 %),
    also with one block whose scale is 30 % off (a broken prediction, under the Huber kernel)."""
    gt = rectangle_walk(40)
    m = np.exp(np.random.default_rng(5).normal(0, 0.02, 40))
    m[0], m[20] = np.exp(0.04), np.exp(0.3)

    def D(s):
        return Sim3(float(s), np.eye(3), np.zeros(3))

    seq = [D(m[k - 1]) @ relative(gt, k - 1, k) @ D(1 / m[k]) for k in range(1, 40)]
    res = optimize_pose_graph(seq, [], GraphConfig(scale_prior_sigma_log=0.02))
    ref = np.array([g.t for g in gt])
    s = umeyama(ref, np.array([g.t for g in res.G])).s
    assert res.iterations > 0
    assert abs(np.log(s)) < 0.01  # the chain alone: block 0's +4 %


def test_no_loops_returns_the_chain():
    _, seq, _ = drifted_ring(K=6)
    for cfg in (REFERENCE, GraphConfig()):
        res = optimize_pose_graph(seq, [], cfg)
        assert res.iterations == 0 and all(close(a, b) for a, b in zip(res.G, chain(seq)))
        assert all(r["trans"] < 1e-9 for r in res.edge_residuals) and res.loops == []


def test_robust_kernel_limits_a_wrong_loop_in_the_reference_graph():
    gt, seq, good = drifted_ring()
    bad = LoopEdge(12, 3, Sim3(1.0, np.eye(3), np.array([30.0, 0, 0])))
    plain = optimize_pose_graph(seq, [good, bad], REFERENCE)
    robust = optimize_pose_graph(seq, [good, bad], REFERENCE.model_copy(update={"robust_loss": "cauchy",
                                                                                "robust_k": 0.5}))
    assert pos_err(robust.G, gt) < pos_err(plain.G, gt)


def test_bad_edges_raise():
    _, seq, _ = drifted_ring(K=4)
    with pytest.raises(RigorError):
        optimize_pose_graph(seq, [LoopEdge(0, 7, Sim3.identity())], GraphConfig())
    with pytest.raises(RigorError):
        optimize_pose_graph(seq, [LoopEdge(0, 2, Sim3.identity(), weight=0.0)], GraphConfig())
    with pytest.raises(RigorError, match="alignment records"):
        optimize_pose_graph(seq, [], GraphConfig(), evidence=[])


def test_presets_choose_the_graph():
    ref = load_config("paper-reference-graph").graph
    assert (ref.weights, ref.robust_loss, ref.consistency, ref.prune) == ("unit", "none", False, False)
    paper = load_config("paper").graph
    assert paper.weights == "information" and paper.consistency and paper.prune and paper.robust_loss != "none"


# --- issue 15: walks with drift, one false or true loop ------------------------------------------------

WALK_BLOCKS = 40  # 1.4 laps of a 14 m x 8 m rectangle, 1.5 m block steps (as the loop world)
LOOP = (30, 1)  # block 30 passes 0.5 m from block 1, 29 edges later


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_a_false_loop_does_not_make_the_walk_worse(seed, direction):
    """Issue 15: a wrong Z (3 m sideways, 20° of yaw) must not make the walk worse than sequential; the
    reference graph (unit weights) is made worse by it (this test would have caught the bug)."""
    gt = rectangle_walk(WALK_BLOCKS)
    seq = noisy_sequential(gt, np.random.default_rng(seed), bias_sign=1.0 if seed % 2 else -1.0)
    bad = LoopEdge(*LOOP, false_loop_Z(gt, *LOOP, trans_m=3.0, rot_deg=20.0, direction=direction))
    a_seq = ate(chain(seq), gt)
    res = optimize_pose_graph(seq, [bad], GraphConfig())
    assert ate(res.G, gt) <= 1.05 * a_seq
    assert not res.loops[0].kept and "inconsistent" in res.loops[0].reason
    assert ate(optimize_pose_graph(seq, [bad], REFERENCE).G, gt) > 2 * a_seq


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_a_true_loop_makes_the_walk_better(seed):
    gt = rectangle_walk(WALK_BLOCKS)
    rng = np.random.default_rng(seed)
    seq = noisy_sequential(gt, rng, bias_sign=1.0 if seed % 2 else -1.0)
    good = LoopEdge(*LOOP, true_loop_Z(gt, *LOOP, rng))
    res = optimize_pose_graph(seq, [good], GraphConfig())
    assert res.loops[0].kept and res.loops[0].residual_after < res.loops[0].residual_before
    assert ate(res.G, gt) < 0.6 * ate(chain(seq), gt)


def test_three_true_loops_and_a_false_one_keep_the_true_set():
    """The consistency check (issue 15): a false loop added to three true ones is left out before the solve."""
    gt = rectangle_walk(WALK_BLOCKS)
    rng = np.random.default_rng(7)
    seq = noisy_sequential(gt, rng)
    true = [LoopEdge(i, j, true_loop_Z(gt, i, j, rng), info={"name": f"T{i}"}) for i, j in ((30, 1), (34, 5), (38, 9))]
    false = LoopEdge(36, 7, false_loop_Z(gt, 36, 7), info={"name": "F"})
    for cfg in (GraphConfig(), GraphConfig(consistency_chain=False)):  # pairwise tests alone suffice here
        res = optimize_pose_graph(seq, true + [false], cfg)
        assert [d.info["name"] for d in res.loops if d.consistent] == ["T30", "T34", "T38"]
        assert [d.kept for d in res.loops] == [True, True, True, False]
    assert ate(res.G, gt) < 0.5 * ate(chain(seq), gt)


def test_pruning_drops_a_loop_the_solve_cannot_satisfy():
    """With the consistency check and the kernel off, the false loop enters the solve, keeps a large
    whitened residual (the chain's information resists it) and is dropped; the graph is solved again
    without it. Kept, it makes the walk worse; the Cauchy kernel alone already limits the damage."""
    gt = rectangle_walk(WALK_BLOCKS)
    rng = np.random.default_rng(3)
    seq = noisy_sequential(gt, rng)
    good = LoopEdge(34, 5, true_loop_Z(gt, 34, 5, rng))
    bad = LoopEdge(*LOOP, false_loop_Z(gt, *LOOP, trans_m=3.0, rot_deg=20.0))
    cfg = GraphConfig(consistency=False, robust_loss="none")
    res = optimize_pose_graph(seq, [good, bad], cfg)
    assert [d.kept for d in res.loops] == [True, False] and res.solves == 2
    assert res.loops[1].reason.startswith("pruned after solve 1") and res.loops[1].residual_after > 10
    only_good = optimize_pose_graph(seq, [good], cfg)
    assert all(close(a, b, 1e-6) for a, b in zip(res.G, only_good.G))
    kept = optimize_pose_graph(seq, [good, bad], cfg.model_copy(update={"prune": False}))
    assert all(d.kept for d in kept.loops) and ate(kept.G, gt) > 2 * ate(res.G, gt)
    cauchy = optimize_pose_graph(seq, [good, bad], GraphConfig(consistency=False, prune=False))
    assert ate(cauchy.G, gt) < 1.1 * ate(res.G, gt)


def test_loop_decisions_round_trip_to_json():
    gt = rectangle_walk(WALK_BLOCKS)
    rng = np.random.default_rng(0)
    seq = noisy_sequential(gt, rng)
    loops = [LoopEdge(*LOOP, true_loop_Z(gt, *LOOP, rng), info={"pano_a": 120, "pano_b": 4}),
             LoopEdge(34, 5, false_loop_Z(gt, 34, 5), info={"pano_a": 136, "pano_b": 20})]
    d = optimize_pose_graph(seq, loops, GraphConfig()).to_json()["loops"]
    assert [x["kept"] for x in d] == [True, False] and d[0]["info"] == {"pano_a": 120, "pano_b": 4}
    assert d[1]["chain_chi2"] > d[0]["chain_chi2"] and d[0]["reason"] == "kept"
    assert set(d[0]) == {"i", "j", "chain_chi2", "consistent", "kept", "residual_before", "residual_after",
                         "reason", "info"}


def test_relative_is_the_truth_the_walk_is_built_from():
    gt = rectangle_walk(8)
    seq = [relative(gt, k - 1, k) for k in range(1, 8)]
    assert all(close(a, b, 1e-9) for a, b in zip(chain(seq), gt)) and ate(chain(seq), gt) < 1e-9
