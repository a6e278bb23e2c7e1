"""Loop consistency (PCM) before the solve: adjoint, first-order cycle covariance, maximum clique."""
import numpy as np
import pytest

from graph_walks import false_loop_Z, noisy_sequential, rectangle_walk, relative, true_loop_Z
from rigor.geometry.sim3 import Sim3, sim3_exp_approx, sim3_log
from rigor.geometry.so3 import so3_exp
from rigor.method.graph_consistency import (ChainCovariance, chain_chi2, check_loops, max_consistent_set,
                                            pair_chi2, sim3_adjoint)


def random_sim3(rng):
    return Sim3(float(rng.uniform(0.5, 2.0)), so3_exp(rng.normal(size=3)), rng.normal(size=3) * 3)


def test_adjoint_moves_a_right_perturbation_to_the_left():
    rng = np.random.default_rng(0)
    for _ in range(10):
        S, d = random_sim3(rng), rng.normal(size=7) * 1e-6
        left = S @ sim3_exp_approx(d) @ S.inverse()
        np.testing.assert_allclose(sim3_log(left), sim3_adjoint(S) @ d, atol=1e-9)  # second order ~1e-10


def test_adjoint_is_a_homomorphism():
    rng = np.random.default_rng(1)
    A, B = random_sim3(rng), random_sim3(rng)
    np.testing.assert_allclose(sim3_adjoint(A @ B), sim3_adjoint(A) @ sim3_adjoint(B), atol=1e-10)
    np.testing.assert_allclose(sim3_adjoint(A.inverse()), np.linalg.inv(sim3_adjoint(A)), atol=1e-10)


@pytest.mark.parametrize("a,b", [(3, 15), (15, 3)])
def test_segment_covariance_matches_monte_carlo(a, b):
    """Independent per-edge noise plus a systematic part shared by every edge, through 12-19 edges with
    lever arms of metres: the first-order covariance matches sampled chains within sampling error."""
    gt = rectangle_walk(20)
    seq = [relative(gt, k - 1, k) for k in range(1, 20)]
    si = np.array([0.01] * 3 + [0.02] * 3 + [0.01])
    sb = np.array([0.004] * 3 + [0.0] * 3 + [0.003])
    seg = ChainCovariance(seq, [si] * 19, [sb] * 19).segment(a, b)
    rng = np.random.default_rng(2)
    E = []
    for _ in range(2000):
        bias = rng.normal(size=7) * sb
        G = [Sim3.identity()]
        for S in seq:
            G.append(G[-1] @ S @ sim3_exp_approx(rng.normal(size=7) * si + bias))
        E.append(sim3_log(seg.M.inverse() @ G[a].inverse() @ G[b]))
    ratio = np.diag(np.cov(np.array(E).T)) / np.diag(seg.cov + seg.bias @ seg.bias.T)
    np.testing.assert_allclose(ratio, 1.0, atol=0.12)  # 2000 samples: ~3 % std of a variance ratio


def test_exact_loops_are_consistent_and_a_wrong_one_is_not():
    gt = rectangle_walk(40)
    seq = [relative(gt, k - 1, k) for k in range(1, 40)]
    s = np.full(7, 0.001)  # 0.06° and 1 mm per edge: a 29-edge chain is good to ~0.3° and a few cm
    cc = ChainCovariance(seq, [s] * 39, [np.zeros(7)] * 39)
    good = (30, 1, relative(gt, 1, 30), s)
    assert chain_chi2(cc, *good) < 1e-12
    assert pair_chi2(cc, good, (34, 5, relative(gt, 5, 34), s)) < 1e-12
    bad = (36, 7, false_loop_Z(gt, 36, 7, trans_m=0.5, rot_deg=2.0), s)
    assert chain_chi2(cc, *bad) > 100 and pair_chi2(cc, good, bad) > 100


def test_max_clique_exact_and_greedy():
    # 0-1-2 a triangle, 3-4 a pair, 5 alone; 2-3 joined
    adj = np.zeros((6, 6), dtype=bool)
    for u, v in ((0, 1), (1, 2), (0, 2), (3, 4), (2, 3)):
        adj[u, v] = adj[v, u] = True
    cost = np.zeros(6)
    for exact in (10, 0):
        assert max_consistent_set(adj, cost, exact) == [0, 1, 2]
    assert max_consistent_set(np.zeros((3, 3), dtype=bool), np.array([5.0, 1.0, 3.0]), 10) == [1]  # tie: lowest cost
    assert max_consistent_set(np.zeros((0, 0), dtype=bool), np.zeros(0), 10) == []


def test_three_true_loops_and_a_false_one():
    """Issue 15's example: three true loops and a false one (3 m, 20°) -> the three true ones."""
    gt = rectangle_walk(40)
    rng = np.random.default_rng(5)
    seq = noisy_sequential(gt, rng)
    si = np.array([np.radians(0.4)] * 3 + [0.012] * 3 + [0.007])
    sb = np.array([np.radians(0.25)] * 3 + [0.005] * 3 + [0.004])
    cc = ChainCovariance(seq, [si] * 39, [sb] * 39)
    sl = np.array([np.radians(0.7)] * 3 + [0.035] * 3 + [0.01])
    loops = [(i, j, true_loop_Z(gt, i, j, rng), sl) for i, j in ((30, 1), (34, 5), (38, 9))]
    loops.insert(2, (36, 7, false_loop_Z(gt, 36, 7), sl))
    thr = 18.475  # chi-square 99 % of 7 degrees of freedom
    for use_chain in (True, False):
        res = check_loops(cc, loops, thr, use_chain, exact_max=25)
        assert res.kept == [0, 1, 3]
        assert res.pair_ok[0, 1] and res.pair_ok[1, 3] and not res.pair_ok[0, 2]
    assert not res.chain_ok[2] or not use_chain
    assert res.chain_chi2[2] > thr > max(res.chain_chi2[[0, 1, 3]])
