"""Sim(3) pose graph over blocks (paper §3.5, eq. 4), solved with gtsam Levenberg–Marquardt.

Nodes: ``G_k = S_world_blockk`` (maps block k into the world = block 0's frame), ``G_0 = I``.
Edges: a sequential edge ``S_{k-1,k}`` (maps block k into block k-1) says ``G_k = G_{k-1} S_{k-1,k}``;
a loop edge ``Z`` mapping block i into block j says ``G_i = G_j Z`` (⇔ ``Z G_i^{-1} G_j = I``, the paper's
residual). gtsam's ``BetweenFactor(X_p, X_q, M)`` penalises ``Local(M, X_p^{-1} X_q)``, so a sequential edge
is ``Between(X_{k-1}, X_k, S_{k-1,k})`` and a loop edge is ``Between(X_j, X_i, Z)``.

``gtsam.Similarity3``'s convention differs from ours; rigor.method.graph_priors owns the conversion (and
the gauge and scale priors).

Issue 15 ("no accepted loop may make a walk worse"), docs/method.md "Pose graph":

- ``weights: information``: diagonal sigmas per edge and component (rigor.method.graph_information);
  ``weights: unit`` is the reference's sigma 1 on everything;
- ``consistency``: before the solve only the largest pairwise-consistent loop set (incl. each loop against
  the chain) enters (rigor.method.graph_consistency);
- ``robust_loss`` on loop edges, on the norm of the whitened residual (gtsam's ``noiseModel.Robust``);
- ``prune``: after a solve the loop with the largest whitened squared residual above the chi-square bound is
  dropped and the graph solved again, at most ``prune_max_rounds`` times.

``fix_scale``: every node gets a prior that pins its log-scale to the chain's (sigma 1e-6 on λ, 1e6 on
the rest), i.e. the scales of the dead-reckoning chain are kept and only rotation and translation move —
the reference's "zero the σ update" formulation, as a soft constraint. Scale priors (a metric predictor's
``scale_prior_sigma_log``, or per-block floor heights, rigor.method.scale) make the walk's scale the blocks'
robust mean instead of block 0's.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X
from scipy.stats import chi2

from rigor.config.stages import GraphConfig
from rigor.core.records import JsonRecord
from rigor.errors import RigorError
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import rotation_angle_deg
from rigor.method.graph_consistency import DOF, consistent_loops
from rigor.method.graph_information import AlignEvidence, EdgeSigmas, loop_sigmas, sequential_sigmas
from rigor.method.graph_plan import PlanFactors
from rigor.method.graph_priors import (ScalePriors, add_priors, chain_at_prior_scale, scale_priors,
                                        sim3_from_gtsam, sim3_to_gtsam)

log = logging.getLogger(__name__)

# Stage declaration (rigor/pipeline/stage_keys.py): bump VERSION when the output changes; the unit key
# covers every config section listed here.
VERSION = "3"
CONFIG_SECTIONS = ("graph",)


class PoseGraphError(RigorError):
    """The pose graph's input is unusable (shapes, non-finite transforms, bad edge indices or weights)."""


@dataclass(frozen=True)
class LoopEdge:
    """A verified loop: ``Z`` maps block ``i``'s frame into block ``j``'s frame. ``weight`` > 0 scales the
    information (sigmas / sqrt(weight)); ``err_a_m``/``err_b_m`` are the attachment residuals of block i's and
    block j's side (m, NaN = unknown: floors only); ``info`` carries identifiers (JSON-serialisable)."""

    i: int
    j: int
    Z: Sim3
    weight: float = 1.0
    info: dict = field(default_factory=dict)
    err_a_m: float = math.nan
    err_b_m: float = math.nan


@dataclass(frozen=True)
class LoopDecision(JsonRecord):
    """What the graph did with one input loop: ``chain_chi2`` its cycle with the chain alone (squared
    Mahalanobis distance, NaN when consistency is off), ``consistent`` (in the kept consistent set),
    ``kept`` (in the final graph), whitened residual norms at the chain (``residual_before``) and at the
    final G (``residual_after``), ``reason`` in words, ``info`` the loop's identifiers."""

    i: int
    j: int
    chain_chi2: float
    consistent: bool
    kept: bool
    residual_before: float
    residual_after: float
    reason: str
    info: dict


@dataclass(frozen=True)
class GraphResult(JsonRecord):
    """Optimised ``G`` (list of K Sim3, block -> world, G[0] = I or, with metric scale priors, ``s_0 I``), LM
    iterations of the final solve (0 = not optimised), the graph error (gtsam's 0.5 Σ whitened squared
    residuals, robust loss on loops) before/after, per-edge residual diagnostics (incl. the whitened norm),
    one :class:`LoopDecision` per input loop, and the number of solves run."""

    G: list[Sim3]
    iterations: int
    error_before: float
    error_after: float
    edge_residuals: list[dict]
    loops: list[LoopDecision] = field(default_factory=list)
    solves: int = 0


def chain(sequential: list[Sim3]) -> list[Sim3]:
    """Dead reckoning: ``G_0 = I``, ``G_k = G_{k-1} @ S_{k-1,k}``; K = len(sequential) + 1 transforms."""
    G = [Sim3.identity()]
    for S in sequential:
        G.append(G[-1] @ S)
    return G


def edge_residual(G_from: Sim3, G_to: Sim3, M: Sim3) -> dict:
    """Residual of an edge that says ``G_from^{-1} G_to = M``: rotation (deg), translation norm and
    |log scale| of ``M^{-1} G_from^{-1} G_to`` (block units)."""
    E = M.inverse() @ G_from.inverse() @ G_to
    return {"rot_deg": float(rotation_angle_deg(np.eye(3), E.R)), "trans": float(np.linalg.norm(E.t)),
            "log_scale": float(abs(np.log(E.s)))}


def whitened_norm(G_from: Sim3, G_to: Sim3, M: Sim3, sigmas: np.ndarray) -> float:
    """Norm of gtsam's ``Local(M, G_from^{-1} G_to)`` divided component-wise by ``sigmas`` (7,)."""
    E = sim3_to_gtsam(M).between(sim3_to_gtsam(G_from).between(sim3_to_gtsam(G_to)))
    return float(np.linalg.norm(gtsam.Similarity3.Logmap(E) / sigmas))


def _check(sequential: list[Sim3], loops: list[LoopEdge], evidence: list | None) -> int:
    K = len(sequential) + 1
    for k, S in enumerate(sequential):
        if not (np.isfinite(S.s) and S.s > 0 and np.isfinite(S.R).all() and np.isfinite(S.t).all()):
            raise PoseGraphError(f"sequential edge {k}->{k + 1} is not a finite similarity (s={S.s}); "
                                 "re-run the alignment stage")
    if evidence is not None and len(evidence) != len(sequential):
        raise PoseGraphError(f"{len(evidence)} alignment records for {len(sequential)} sequential edges; "
                             "re-run the alignment stage")
    for e in loops:
        if not (0 <= e.i < K and 0 <= e.j < K and e.i != e.j):
            raise PoseGraphError(f"loop edge ({e.i}, {e.j}) does not join two distinct blocks of 0..{K - 1}")
        if not (np.isfinite(e.weight) and e.weight > 0) or not (np.isfinite(e.Z.s) and e.Z.s > 0):
            raise PoseGraphError(f"loop edge ({e.i}, {e.j}) has weight {e.weight} / scale {e.Z.s}; both must be > 0")
    return K


def _loop_noise(sig: EdgeSigmas, robust_loss: str, robust_k: float):
    base = gtsam.noiseModel.Diagonal.Sigmas(sig.total())
    if robust_loss == "none":
        return base
    kernel = {"huber": gtsam.noiseModel.mEstimator.Huber, "cauchy": gtsam.noiseModel.mEstimator.Cauchy}
    return gtsam.noiseModel.Robust.Create(kernel[robust_loss].Create(robust_k), base)


def _graph(sequential: list[Sim3], seq_sig: list[EdgeSigmas], loops: list[tuple[LoopEdge, EdgeSigmas]],
           init: list[Sim3], cfg: GraphConfig, robust_loss: str, priors: ScalePriors | None,
           plan: PlanFactors | None = None) -> gtsam.NonlinearFactorGraph:
    graph = gtsam.NonlinearFactorGraph()
    add_priors(graph, init, cfg, priors, plan, robust_loss != "none")
    for k, (S, sig) in enumerate(zip(sequential, seq_sig), start=1):
        graph.add(gtsam.BetweenFactorSimilarity3(X(k - 1), X(k), sim3_to_gtsam(S),
                                                 gtsam.noiseModel.Diagonal.Sigmas(sig.total())))
    for e, sig in loops:
        graph.add(gtsam.BetweenFactorSimilarity3(X(e.j), X(e.i), sim3_to_gtsam(e.Z),
                                                 _loop_noise(sig, robust_loss, cfg.robust_k)))
    return graph


def _lm(graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, max_iters: int) -> tuple[gtsam.Values, int]:
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(max_iters)
    params.setRelativeErrorTol(1e-10)
    params.setAbsoluteErrorTol(1e-12)
    opt = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
    return opt.optimize(), int(opt.iterations())


def _solve(sequential: list[Sim3], seq_sig: list[EdgeSigmas], loops: list[tuple[LoopEdge, EdgeSigmas]],
           init: list[Sim3], cfg: GraphConfig, priors: ScalePriors | None, plan: PlanFactors | None = None
           ) -> tuple[list[Sim3], int, float, float]:
    """LM from the chain ``init``: (G with the gauge re-fixed exactly, iterations, error before, after).

    With a robust kernel and the consistency check on, the loops are first solved as plain Gaussians and the
    robust graph starts from that solution: a redescending kernel started at the chain sees a loop that closes
    metres of drift at a whitened residual of ~100 and all but ignores it (a local minimum), although the
    check found it consistent with the chain's uncertainty. Without the check the kernel starts at the chain
    (it is then the only defence). The gauge is re-fixed rigidly: ``G_0`` becomes ``Sim3(s_0, I, 0)``
    (``s_0`` = 1 unless scale priors act); with plan factors it is not (the plan fixes the world)."""
    values = gtsam.Values()
    for k, G in enumerate(init):
        values.insert(X(k), sim3_to_gtsam(G))
    graph = _graph(sequential, seq_sig, loops, init, cfg, cfg.robust_loss, priors, plan)
    start, iters = values, 0
    if cfg.robust_loss != "none" and cfg.consistency and (loops or plan is not None):
        start, iters = _lm(_graph(sequential, seq_sig, loops, init, cfg, "none", priors, plan), values,
                           cfg.max_iters)
    result, more = _lm(graph, start, cfg.max_iters)
    G = [sim3_from_gtsam(result.atSimilarity3(X(k))) for k in range(len(init))]
    if plan is not None:
        return G, iters + more, float(graph.error(values)), float(graph.error(result))
    s0 = G[0].s if priors is not None else 1.0
    W = Sim3(s0, np.eye(3), np.zeros(3)) @ G[0].inverse()
    G = [Sim3(s0, np.eye(3), np.zeros(3))] + [W @ g for g in G[1:]]
    return G, iters + more, float(graph.error(values)), float(graph.error(result))


def optimize_pose_graph(sequential: list[Sim3], loops: list[LoopEdge], cfg: GraphConfig,
                        evidence: list[AlignEvidence] | None = None, plan: PlanFactors | None = None,
                        scale: ScalePriors | None = None) -> GraphResult:
    """Optimise block -> world similarities from K-1 sequential edges and verified loop edges.

    ``sequential[k-1] = S_{k-1,k}`` maps block k into block k-1; ``evidence[k-1]`` is its alignment record
    (None: floors only). Initial estimate: the chain. Loops go through the consistency check, the solve and
    the pruning rounds (module docstring); without loops left the chain is returned as is (iterations 0).
    After LM the gauge is re-fixed exactly: ``G_0 = I`` (with scale priors: ``s_0 I``). With
    ``plan`` (graph_plan.py) the plan factors enter every solve and G keeps the world frame of
    ``plan.T_map_world`` (no re-fixing). ``scale``: measured per-block scale priors (e.g. the floors of
    rigor.method.scale), in place of the metric predictor's ``scale_prior_sigma_log``; LM then starts from
    the chain scaled to their median level. With plan factors or scale priors a solve runs even without loops.
    """
    K = _check(sequential, loops, evidence)
    init = chain(sequential)
    seq_sig = [sequential_sigmas(ev, cfg) for ev in (evidence if evidence is not None else [None] * (K - 1))]
    loop_sig = [loop_sigmas(e.err_a_m, e.err_b_m, cfg, e.weight) for e in loops]
    chain_chi, active, why = consistent_loops(sequential, seq_sig, [(e.i, e.j, e.Z) for e in loops], loop_sig, cfg)
    consistent = set(active)
    G, iters, e0, e1, solves = init, 0, 0.0, 0.0, 0
    bound = float(chi2.ppf(cfg.prune_quantile, DOF))
    priors = scale_priors(cfg, K, scale)
    start = chain_at_prior_scale(init, priors if scale is not None else None)  # measured priors only
    always = plan is not None or priors is not None  # priors act without loops
    while active or (always and solves == 0):
        G, iters, e0, e1 = _solve(sequential, seq_sig, [(loops[a], loop_sig[a]) for a in active], start, cfg,
                                  priors, plan)
        solves += 1
        if not active:
            break
        r2 = [whitened_norm(G[loops[a].j], G[loops[a].i], loops[a].Z, loop_sig[a].total()) ** 2 for a in active]
        worst = int(np.argmax(r2))
        if not cfg.prune or r2[worst] <= bound:
            break
        if solves > cfg.prune_max_rounds:
            for a, r in zip(active, r2):
                why[a] = (f"kept: whitened squared residual {r:.3g} > {bound:.3g} after the last pruning round"
                          if r > bound else "")
            break
        why[active[worst]] = f"pruned after solve {solves}: whitened squared residual {r2[worst]:.3g} > {bound:.3g}"
        del active[worst]
    if not active and not always:
        G, iters, e0, e1 = init, 0, 0.0, 0.0
    decisions = [LoopDecision(e.i, e.j, float(chain_chi[a]), a in consistent, a in active,
                              whitened_norm(init[e.j], init[e.i], e.Z, loop_sig[a].total()),
                              whitened_norm(G[e.j], G[e.i], e.Z, loop_sig[a].total()), why[a] or "kept", e.info)
                 for a, e in enumerate(loops)]
    out = GraphResult(G, iters, e0, e1, _residuals(G, sequential, seq_sig, loops, loop_sig), decisions, solves)
    log.info("pose graph: %d blocks, %d loops -> %d consistent -> %d kept, %d solves, %d LM iterations, "
             "error %.4g -> %.4g", K, len(loops), len(consistent), len(active), solves, iters, e0, e1)
    return out


def _residuals(G, sequential, seq_sig, loops, loop_sig) -> list[dict]:
    out = [{"kind": "sequential", "i": k, "j": k - 1, **edge_residual(G[k - 1], G[k], S),
            "whitened": whitened_norm(G[k - 1], G[k], S, sig.total())}
           for k, (S, sig) in enumerate(zip(sequential, seq_sig), start=1)]
    out += [{"kind": "loop", "i": e.i, "j": e.j, **edge_residual(G[e.j], G[e.i], e.Z),
             "whitened": whitened_norm(G[e.j], G[e.i], e.Z, sig.total())} for e, sig in zip(loops, loop_sig)]
    return out
