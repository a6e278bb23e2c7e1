"""Gauge and scale priors of the Sim(3) pose graph (rigor.method.graph), and the one owner of the conversion
between our ``Sim3`` and ``gtsam.Similarity3``.

gtsam's convention differs from ours: ``transformFrom(p) = s (R p + t_g)`` and ``matrix() = [[R, t_g],
[0, 1/s]]``. Ours is ``x -> s R x + t``, so ``t_g = t / s``. Its tangent vector is ``[ω(3), u(3), λ = log s]``.

Priors:

- the gauge: block 0's pose at the identity (without its log-scale when scale priors act; with plan factors
  the plan fixes the world instead, rigor.method.graph_plan);
- ``fix_scale``: every node's log-scale pinned to the chain's;
- :class:`ScalePriors`: each block's log-scale in the world ~ its own measurement (a metric predictor: 0 for
  every block, ``graph.scale_prior_sigma_log``; the camera height over each block's own floor:
  rigor.method.scale), under a Huber kernel, so the walk's scale is the blocks' robust mean, not block 0's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

from rigor.config.stages import GraphConfig
from rigor.core.records import JsonRecord
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import proj_so3
from rigor.method.graph_plan import PlanFactors, add_plan_factors

GAUGE_SIGMA = 1e-6
FREE_SIGMA = 1e6
SCALE_PRIOR_HUBER_K = 3.0  # a block whose scale is off by > 3 sigma pulls linearly, not quadratically


def sim3_to_gtsam(S: Sim3) -> gtsam.Similarity3:
    """Our ``Sim3(s, R, t)`` (x -> s R x + t) -> the same map as a ``gtsam.Similarity3(R, t / s, s)``."""
    return gtsam.Similarity3(gtsam.Rot3(np.asarray(S.R, dtype=np.float64)),
                             np.asarray(S.t, dtype=np.float64) / S.s, float(S.s))


def sim3_from_gtsam(g: gtsam.Similarity3) -> Sim3:
    """``gtsam.Similarity3`` (p -> s (R p + t_g)) -> our ``Sim3(s, R, s t_g)``."""
    s = float(g.scale())
    return Sim3(s, proj_so3(np.asarray(g.rotation().matrix())), s * np.asarray(g.translation(), dtype=np.float64))


@dataclass(frozen=True)
class ScalePriors(JsonRecord):
    """Per-block scale measurements: ``log_scale[k]`` the log of the scale block k should have in the world
    (NaN: block k has none), each with log-scale sigma ``sigma_log``; ``source`` in words."""

    log_scale: tuple[float, ...]
    sigma_log: float
    source: str


def scale_priors(cfg: GraphConfig, n_blocks: int, measured: ScalePriors | None) -> ScalePriors | None:
    """The scale priors that act: none with ``fix_scale``; else the ``measured`` ones (e.g. floors), else the
    metric predictor's (every block's log-scale 0, ``scale_prior_sigma_log``), else none."""
    if cfg.fix_scale:
        return None
    if measured is not None:
        if len(measured.log_scale) != n_blocks:
            raise ValueError(f"{len(measured.log_scale)} scale priors for {n_blocks} blocks")
        return measured
    if cfg.scale_prior_sigma_log > 0:
        return ScalePriors((0.0,) * n_blocks, cfg.scale_prior_sigma_log, "metric predictor")
    return None


def chain_at_prior_scale(init: list[Sim3], priors: ScalePriors | None) -> list[Sim3]:
    """The chain ``init`` scaled about the world origin to the priors' median level (the start of LM; a
    global similarity leaves every relative edge of the chain as it was)."""
    if priors is None:
        return init
    d = [m - math.log(G.s) for m, G in zip(priors.log_scale, init) if math.isfinite(m)]
    if not d:
        return init
    S = Sim3(float(math.exp(np.median(d))), np.eye(3), np.zeros(3))
    return [S @ G for G in init]


def add_priors(graph: gtsam.NonlinearFactorGraph, init: list[Sim3], cfg: GraphConfig,
               priors: ScalePriors | None, plan: PlanFactors | None = None, robust: bool = True) -> None:
    """Gauge and scale priors at the chain ``init`` (module docstring); only the log-scale of a scale prior's
    mean differs from the chain."""
    if plan is not None:  # the plan fixes x, y, yaw; block 0 keeps height, tilt (and scale) (graph_plan.py)
        add_plan_factors(graph, plan, init, X, sim3_from_gtsam, robust)
    else:
        gauge = np.array([GAUGE_SIGMA] * 6 + [FREE_SIGMA if priors is not None else GAUGE_SIGMA])
        graph.add(gtsam.PriorFactorSimilarity3(X(0), gtsam.Similarity3(), gtsam.noiseModel.Diagonal.Sigmas(gauge)))
    if cfg.fix_scale:
        pin = gtsam.noiseModel.Diagonal.Sigmas(np.array([FREE_SIGMA] * 6 + [GAUGE_SIGMA]))
        for k, G in enumerate(init):
            graph.add(gtsam.PriorFactorSimilarity3(X(k), sim3_to_gtsam(G), pin))
        return
    if priors is None:
        return
    pin = gtsam.noiseModel.Robust.Create(
        gtsam.noiseModel.mEstimator.Huber.Create(SCALE_PRIOR_HUBER_K),
        gtsam.noiseModel.Diagonal.Sigmas(np.array([FREE_SIGMA] * 6 + [priors.sigma_log])))
    for k, (G, m) in enumerate(zip(init, priors.log_scale)):
        if math.isfinite(m):
            graph.add(gtsam.PriorFactorSimilarity3(X(k), sim3_to_gtsam(Sim3(math.exp(m), G.R, G.t)), pin))
