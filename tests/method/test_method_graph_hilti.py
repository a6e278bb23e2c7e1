"""Issue 15 at the graph level on a real walk (Hilti floor 2, 188 m, 137 blocks): false loops like the
simulator's (panoramas 15-33 m apart placed on each other) next to true ones."""
from pathlib import Path

import numpy as np
import pytest
from graph_walks import ate, noisy_sequential, simulated_false_loop_Z, true_loop_Z, tum_blocks

from rigor.config.stages import GraphConfig
from rigor.method.graph import LoopEdge, chain, optimize_pose_graph

HILTI = Path(__file__).resolve().parents[3] / "shared/data/hilti"
WALK = HILTI / "groundtruth/floor_2_2025-05-05_run_1.txt"
REFERENCE = GraphConfig(weights="unit", robust_loss="none", consistency=False, prune=False)


@pytest.fixture(scope="module")
def gt():
    if not WALK.is_file():
        pytest.skip(f"Hilti ground truth not found at {WALK} (shared data of the project)")
    return tum_blocks(WALK)


def far_pairs(gt, lo_m=15.0, hi_m=33.0, min_gap=20):
    P = np.array([g.t for g in gt])
    D = np.linalg.norm(P[:, None] - P[None], axis=2)
    return [(i, j) for i in range(len(gt)) for j in range(i - min_gap) if lo_m <= D[i, j] <= hi_m]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_five_false_loops_and_a_true_one_do_not_make_the_walk_worse(gt, seed):
    """The issue's case: one true loop and five false ones that passed every gate. The reference graph
    comes out several times worse than sequential; the default graph keeps only the true loop."""
    rng = np.random.default_rng(seed)
    seq = noisy_sequential(gt, rng, bias_sign=1.0 if seed % 2 else -1.0)
    pairs = far_pairs(gt)
    false = [LoopEdge(*pairs[k], simulated_false_loop_Z(rng), info={"true": False})
             for k in rng.choice(len(pairs), 5, replace=False)]
    loops = [LoopEdge(130, 103, true_loop_Z(gt, 130, 103, rng), info={"true": True})] + false
    a_seq = ate(chain(seq), gt)
    res = optimize_pose_graph(seq, loops, GraphConfig())
    assert ate(res.G, gt) <= 1.05 * a_seq
    assert [d.kept for d in res.loops] == [True] + [False] * 5
    assert ate(optimize_pose_graph(seq, loops, REFERENCE).G, gt) > 3 * a_seq


def test_the_robust_solve_starts_from_the_gaussian_one(gt):
    """Two true loops on a chain drifting 1.5x the information model: a Cauchy kernel started at the chain
    all but ignores the loop that closes 100 edges (whitened residual ~175), which is then pruned; started
    from the Gaussian solution of the consistent loops it keeps both."""
    rng = np.random.default_rng(101)
    seq = noisy_sequential(gt, rng, bias_sign=1.0, noise=1.5)
    loops = [LoopEdge(i, j, true_loop_Z(gt, i, j, rng)) for i, j in ((99, 1), (130, 103))]
    a_seq = ate(chain(seq), gt)
    warm = optimize_pose_graph(seq, loops, GraphConfig())
    cold = optimize_pose_graph(seq, loops, GraphConfig(consistency=False))  # no check: kernel from the chain
    assert all(d.consistent and d.kept for d in warm.loops) and ate(warm.G, gt) < 0.2 * a_seq
    assert not cold.loops[0].kept and cold.loops[0].reason.startswith("pruned") and ate(cold.G, gt) > 0.8 * a_seq
