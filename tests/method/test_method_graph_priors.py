"""Measured per-block scale priors of the pose graph (rigor.method.graph_priors): each block's own scale
measurement (e.g. the camera height over its floor, rigor.method.scale) corrects a chain whose scale drifts
and whose blocks each have an arbitrary scale, with or without loops; which priors act; the LM start."""
import math

import numpy as np
import pytest
from graph_walks import ate, rectangle_walk, relative

from rigor.config.stages import GraphConfig
from rigor.geometry.sim3 import Sim3
from rigor.method.graph import chain, optimize_pose_graph
from rigor.method.graph_priors import ScalePriors, chain_at_prior_scale, scale_priors


def D(s):
    return Sim3(float(s), np.eye(3), np.zeros(3))


def nonmetric_walk(n=40, drift=0.01, seed=0):
    """Block k's frame is the truth scaled by 1/m_k (m_k arbitrary: a non-metric predictor), its sequential
    edge carries a 1 % scale drift; the true world scale of block k is 1/m_k."""
    gt = rectangle_walk(n)
    m = np.exp(np.random.default_rng(seed).normal(0, 0.5, n))
    seq = [D(m[k - 1]) @ relative(gt, k - 1, k) @ D(1 / m[k]) @ D(1 + drift) for k in range(1, n)]
    return gt, m, seq


def test_floor_priors_remove_a_drifting_chain_scale_without_loops():
    gt, m, seq = nonmetric_walk()
    rng = np.random.default_rng(1)
    log_s = -np.log(m) + rng.normal(0, 0.02, len(m))      # each block's floor: 2 % noise
    log_s[[3, 17]] = math.nan                              # two blocks saw no floor
    log_s[25] += 0.3                                       # one took a table for the floor
    priors = ScalePriors(tuple(log_s), 0.05, "floors")
    res = optimize_pose_graph(seq, [], GraphConfig(), scale=priors)
    plain = chain(seq)
    assert res.iterations > 0
    assert ate(plain, gt, with_scale=False) > 5 * ate(res.G, gt, with_scale=False)
    assert ate(res.G, gt, with_scale=False) < 0.15
    # world scale / true world scale at both ends: the chain has block 0's arbitrary scale and 1.01^39 more
    # at its end; the graph balances the edges' drift against the priors
    chain_ends = [abs(np.log(plain[k].s * m[k] / (plain[0].s * m[0]))) for k in (0, len(m) - 1)]
    ends = [abs(np.log(res.G[k].s * m[k])) for k in (0, len(m) - 1)]
    assert chain_ends[1] > 0.35 and max(ends) < 0.08, ends
    assert np.allclose(res.G[0].R, np.eye(3)) and np.allclose(res.G[0].t, 0)


def test_floor_priors_act_beside_a_loop():
    gt, m, seq = nonmetric_walk(seed=2)
    from rigor.method.graph import LoopEdge

    loop = LoopEdge(30, 1, D(m[1]) @ relative(gt, 1, 30) @ D(1 / m[30]))
    priors = ScalePriors(tuple(-np.log(m)), 0.05, "floors")
    with_p = optimize_pose_graph(seq, [loop], GraphConfig(), scale=priors)
    without = optimize_pose_graph(seq, [loop], GraphConfig())
    assert with_p.loops[0].kept
    assert ate(with_p.G, gt, with_scale=False) < 0.5 * ate(without.G, gt, with_scale=False)


def test_which_priors_act():
    measured = ScalePriors((0.1, 0.2), 0.05, "floors")
    assert scale_priors(GraphConfig(), 2, None) is None
    assert scale_priors(GraphConfig(fix_scale=True), 2, measured) is None
    assert scale_priors(GraphConfig(scale_prior_sigma_log=0.02), 2, measured) is measured
    metric = scale_priors(GraphConfig(scale_prior_sigma_log=0.02), 2, None)
    assert metric.log_scale == (0.0, 0.0) and metric.sigma_log == 0.02
    with pytest.raises(ValueError, match="3 scale priors for 2 blocks"):
        scale_priors(GraphConfig(), 2, ScalePriors((0.0,) * 3, 0.05, "floors"))


def test_the_lm_start_is_the_chain_at_the_priors_level():
    _, m, seq = nonmetric_walk(n=6)
    init = chain(seq)
    start = chain_at_prior_scale(init, ScalePriors(tuple(-np.log(m)), 0.05, "floors"))
    level = np.median([math.log(G.s) + math.log(mk) for G, mk in zip(start, m)])
    assert abs(level) < 1e-12
    for k in range(1, 6):                                   # every relative edge unchanged
        E = (start[k - 1].inverse() @ start[k]).inverse() @ (init[k - 1].inverse() @ init[k])
        assert abs(E.s - 1) < 1e-12 and np.allclose(E.R, np.eye(3)) and np.allclose(E.t, 0, atol=1e-9)
    assert chain_at_prior_scale(init, None) is init
