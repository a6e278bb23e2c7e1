"""Sim(3) pose graph over blocks (paper §3.5, eq. 4), solved with gtsam Levenberg–Marquardt.

Nodes: ``G_k = S_world_blockk`` (maps block k into the world = block 0's frame), ``G_0 = I``.
Edges: a sequential edge ``S_{k-1,k}`` (maps block k into block k-1) says ``G_k = G_{k-1} S_{k-1,k}``;
a loop edge ``Z`` mapping block i into block j says ``G_i = G_j Z`` (⇔ ``Z G_i^{-1} G_j = I``, the paper's
residual). gtsam's ``BetweenFactor(X_p, X_q, M)`` penalises ``Local(M, X_p^{-1} X_q)``, so a sequential edge
is ``Between(X_{k-1}, X_k, S_{k-1,k})`` and a loop edge is ``Between(X_j, X_i, Z)``.

This module is the only place that touches ``gtsam.Similarity3``, whose convention differs from ours:
``transformFrom(p) = s (R p + t_g)`` and ``matrix() = [[R, t_g], [0, 1/s]]``. Ours is ``x -> s R x + t``,
so ``t_g = t / s``. Its tangent vector is ``[ω(3), u(3), λ = log s]``.

``fix_scale``: every node gets a prior that pins its log-scale to the chain's (sigma 1e-6 on λ, 1e6 on
the rest), i.e. the scales of the dead-reckoning chain are kept and only rotation and translation move —
the reference's "zero the σ update" formulation, as a soft constraint.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

from rigor.config.stages import GraphConfig
from rigor.core.records import JsonRecord
from rigor.errors import RigorError
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import proj_so3, rotation_angle_deg

log = logging.getLogger(__name__)

# Stage declaration (rigor/pipeline/stage_keys.py): bump VERSION when the output changes; the unit key
# covers every config section listed here.
VERSION = "1"
CONFIG_SECTIONS = ("graph",)

_GAUGE_SIGMA = 1e-6
_FREE_SIGMA = 1e6


class PoseGraphError(RigorError):
    """The pose graph's input is unusable (shapes, non-finite transforms, bad edge indices or weights)."""


def sim3_to_gtsam(S: Sim3) -> gtsam.Similarity3:
    """Our ``Sim3(s, R, t)`` (x -> s R x + t) -> the same map as a ``gtsam.Similarity3(R, t / s, s)``."""
    return gtsam.Similarity3(gtsam.Rot3(np.asarray(S.R, dtype=np.float64)),
                             np.asarray(S.t, dtype=np.float64) / S.s, float(S.s))


def sim3_from_gtsam(g: gtsam.Similarity3) -> Sim3:
    """``gtsam.Similarity3`` (p -> s (R p + t_g)) -> our ``Sim3(s, R, s t_g)``."""
    s = float(g.scale())
    return Sim3(s, proj_so3(np.asarray(g.rotation().matrix())), s * np.asarray(g.translation(), dtype=np.float64))


@dataclass(frozen=True)
class LoopEdge:
    """A verified loop: ``Z`` maps block ``i``'s frame into block ``j``'s frame. ``weight`` > 0 scales the
    information (sigma = loop_sigma / sqrt(weight)); ``info`` carries diagnostics (JSON-serialisable)."""

    i: int
    j: int
    Z: Sim3
    weight: float = 1.0
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class GraphResult(JsonRecord):
    """Optimised ``G`` (list of K Sim3, block -> world, G[0] = I), LM iterations (0 = not optimised), the
    graph error (gtsam's 0.5 Σ whitened squared residuals) before/after, per-edge residual diagnostics."""

    G: list[Sim3]
    iterations: int
    error_before: float
    error_after: float
    edge_residuals: list[dict]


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


def _check(sequential: list[Sim3], loops: list[LoopEdge]) -> int:
    K = len(sequential) + 1
    for k, S in enumerate(sequential):
        if not (np.isfinite(S.s) and S.s > 0 and np.isfinite(S.R).all() and np.isfinite(S.t).all()):
            raise PoseGraphError(f"sequential edge {k}->{k + 1} is not a finite similarity (s={S.s}); "
                                 "re-run the alignment stage")
    for e in loops:
        if not (0 <= e.i < K and 0 <= e.j < K and e.i != e.j):
            raise PoseGraphError(f"loop edge ({e.i}, {e.j}) does not join two distinct blocks of 0..{K - 1}")
        if not (np.isfinite(e.weight) and e.weight > 0) or not (np.isfinite(e.Z.s) and e.Z.s > 0):
            raise PoseGraphError(f"loop edge ({e.i}, {e.j}) has weight {e.weight} / scale {e.Z.s}; both must be > 0")
    return K


def _loop_noise(cfg: GraphConfig, weight: float):
    base = gtsam.noiseModel.Isotropic.Sigma(7, cfg.loop_sigma / np.sqrt(weight))
    if cfg.robust_loss == "none":
        return base
    kernel = {"huber": gtsam.noiseModel.mEstimator.Huber, "cauchy": gtsam.noiseModel.mEstimator.Cauchy}
    return gtsam.noiseModel.Robust.Create(kernel[cfg.robust_loss].Create(cfg.robust_k), base)


def _build(sequential, loops, init, cfg):
    graph = gtsam.NonlinearFactorGraph()
    graph.add(gtsam.PriorFactorSimilarity3(X(0), gtsam.Similarity3(), gtsam.noiseModel.Isotropic.Sigma(7, _GAUGE_SIGMA)))
    seq_noise = gtsam.noiseModel.Isotropic.Sigma(7, cfg.sequential_sigma)
    for k, S in enumerate(sequential, start=1):
        graph.add(gtsam.BetweenFactorSimilarity3(X(k - 1), X(k), sim3_to_gtsam(S), seq_noise))
    for e in loops:
        graph.add(gtsam.BetweenFactorSimilarity3(X(e.j), X(e.i), sim3_to_gtsam(e.Z), _loop_noise(cfg, e.weight)))
    if cfg.fix_scale:
        pin = gtsam.noiseModel.Diagonal.Sigmas(np.array([_FREE_SIGMA] * 6 + [_GAUGE_SIGMA]))
        for k, G in enumerate(init):
            graph.add(gtsam.PriorFactorSimilarity3(X(k), sim3_to_gtsam(G), pin))
    values = gtsam.Values()
    for k, G in enumerate(init):
        values.insert(X(k), sim3_to_gtsam(G))
    return graph, values


def _residuals(G: list[Sim3], sequential: list[Sim3], loops: list[LoopEdge]) -> list[dict]:
    out = [{"kind": "sequential", "i": k, "j": k - 1, **edge_residual(G[k - 1], G[k], S)}
           for k, S in enumerate(sequential, start=1)]
    out += [{"kind": "loop", "i": e.i, "j": e.j, **edge_residual(G[e.j], G[e.i], e.Z)} for e in loops]
    return out


def optimize_pose_graph(sequential: list[Sim3], loops: list[LoopEdge], cfg: GraphConfig) -> GraphResult:
    """Optimise block -> world similarities from K-1 sequential edges and verified loop edges.

    ``sequential[k-1] = S_{k-1,k}`` maps block k into block k-1. Initial estimate: the chain. Without loops
    the chain is returned as is (iterations 0). After LM the gauge is re-fixed exactly (``G_k <- G_0^{-1} G_k``).
    """
    K = _check(sequential, loops)
    init = chain(sequential)
    if not loops:
        return GraphResult(init, 0, 0.0, 0.0, _residuals(init, sequential, []))
    graph, values = _build(sequential, loops, init, cfg)
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(cfg.max_iters)
    params.setRelativeErrorTol(1e-10)
    params.setAbsoluteErrorTol(1e-12)
    opt = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
    result = opt.optimize()
    G = [sim3_from_gtsam(result.atSimilarity3(X(k))) for k in range(K)]
    G0_inv = G[0].inverse()
    G = [Sim3.identity()] + [G0_inv @ g for g in G[1:]]
    out = GraphResult(G, int(opt.iterations()), float(graph.error(values)), float(graph.error(result)),
                      _residuals(G, sequential, loops))
    log.info("pose graph: %d blocks, %d loops, %d LM iterations, error %.4g -> %.4g", K, len(loops),
             out.iterations, out.error_before, out.error_after)
    return out
