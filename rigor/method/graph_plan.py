"""Plan factors of the pose graph (``graph.floorplan_factors``, beyond the paper; docs/localization.md).

A block's wall slice registered locally to the floor plan says where that block lies in the map: the map
position (x, y) of a point ``centre`` of the block (its slice centroid, block frame) and the map heading of a
horizontal direction ``heading`` of the block. With the map frame fixed by the global registration
(``T_map_world``, rigid), this is an absolute (x, y, yaw) factor on node ``X_k = G_k`` with the fit's
information (3, 3) under a Cauchy kernel. The other four degrees of freedom of the walk (height, tilt and,
unless the metric scale gauge is on, scale) are held by a gauge factor on block 0 at its initial value; the
usual gauge (block 0 = identity) is dropped, because the plan now fixes x, y and yaw of the world.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import gtsam
import numpy as np

from rigor.core.records import JsonRecord
from rigor.geometry.sim3 import Sim3

_STEP = 1e-6
_GAUGE_SIGMA = 1e-6


@dataclass(frozen=True)
class PlanConstraint(JsonRecord):
    """Block ``block``'s plan fit: ``centre`` (3,) and unit ``heading`` (3,) in the block's frame should map to
    map (x, y) = ``target_xy`` and heading ``target_yaw_rad``; ``information`` (3x3 nested tuples) of
    (x m, y m, yaw rad)."""

    block: int
    centre: tuple[float, float, float]
    heading: tuple[float, float, float]
    target_xy: tuple[float, float]
    target_yaw_rad: float
    information: tuple[tuple[float, float, float], ...]


@dataclass(frozen=True)
class PlanFactors(JsonRecord):
    """Everything the graph needs: rigid ``T_map_world`` (4x4 nested tuples), the per-block constraints, the
    Cauchy width ``robust_k`` (whitened units) and whether scale stays free (the metric scale gauge is on)."""

    T_map_world: tuple[tuple[float, ...], ...]
    constraints: tuple[PlanConstraint, ...]
    robust_k: float = 2.0
    scale_free: bool = False


def _map_sim3(T_map_world: np.ndarray, G: Sim3) -> Sim3:
    return Sim3(1.0, T_map_world[:3, :3], T_map_world[:3, 3]) @ G


def plan_error(S_map_block: Sim3, c: PlanConstraint) -> np.ndarray:
    """(3,) map x, y error (m) of the block's centre and heading error (rad, wrapped)."""
    p = S_map_block.apply(np.asarray(c.centre, dtype=np.float64)[None])[0]
    d = S_map_block.R @ np.asarray(c.heading)
    dyaw = (np.arctan2(d[1], d[0]) - c.target_yaw_rad + np.pi) % (2 * np.pi) - np.pi
    return np.array([p[0] - c.target_xy[0], p[1] - c.target_xy[1], dyaw])


def _gauge_error(S_map_block: Sim3, ref: Sim3, up_block: np.ndarray, scale_free: bool) -> np.ndarray:
    u = S_map_block.R @ up_block
    e = [S_map_block.t[2] - ref.t[2], u[0], u[1]]
    return np.array(e if scale_free else e + [np.log(S_map_block.s / ref.s)])


def _numeric(fn, key, values, jacobians, to_sim3):
    X = values.atSimilarity3(key)
    e0 = fn(to_sim3(X))
    if jacobians is not None:
        J = np.zeros((len(e0), 7))
        for i in range(7):
            v = np.zeros(7)
            v[i] = _STEP
            J[:, i] = (fn(to_sim3(X.retract(v))) - e0) / _STEP
        jacobians[0] = J
    return e0


def add_plan_factors(graph, plan: PlanFactors, init: list[Sim3], key, to_sim3, robust: bool = True) -> None:
    """Add the gauge factor on block 0 and one (x, y, yaw) factor per constraint to ``graph``, robust unless
    ``robust`` is false (the Gaussian pre-solve: a block's correction is whitened residual >> k at the chain).
    ``key(k)`` is block k's gtsam key, ``to_sim3`` converts a gtsam Similarity3 into :class:`Sim3`."""
    T = np.asarray(plan.T_map_world, dtype=np.float64)
    ref = _map_sim3(T, init[0])
    up_block = ref.R.T @ np.array([0.0, 0.0, 1.0])
    gauge = partial(_gauge_error, ref=ref, up_block=up_block, scale_free=plan.scale_free)
    n = 3 if plan.scale_free else 4
    graph.add(gtsam.CustomFactor(gtsam.noiseModel.Isotropic.Sigma(n, _GAUGE_SIGMA), [key(0)],
                                 _wrap(lambda S: gauge(_map_sim3(T, S)), to_sim3)))
    kernel = gtsam.noiseModel.mEstimator.Cauchy.Create(plan.robust_k)
    for c in plan.constraints:
        info = np.asarray(c.information, dtype=np.float64)
        noise = gtsam.noiseModel.Gaussian.Information(info)
        noise = gtsam.noiseModel.Robust.Create(kernel, noise) if robust else noise
        graph.add(gtsam.CustomFactor(noise, [key(c.block)],
                                     _wrap(lambda S, c=c: plan_error(_map_sim3(T, S), c), to_sim3)))


def _wrap(fn, to_sim3):
    def error(this, values, jacobians):
        return _numeric(fn, this.keys()[0], values, jacobians, to_sim3)
    return error


def plan_residuals(G: list[Sim3], plan: PlanFactors) -> list[dict]:
    """Per constraint at ``G``: block, x/y/yaw error and the whitened norm (JSON-ready)."""
    T = np.asarray(plan.T_map_world, dtype=np.float64)
    out = []
    for c in plan.constraints:
        e = plan_error(_map_sim3(T, G[c.block]), c)
        w = float(np.sqrt(e @ np.asarray(c.information) @ e))
        out.append({"block": c.block, "dx_m": float(e[0]), "dy_m": float(e[1]),
                    "dyaw_deg": float(np.degrees(e[2])), "whitened": w})
    return out
