"""Geometry registration of a reconstruction onto the GT cloud (the authors' code).

The trajectory Sim(3) (Umeyama over the associated centres) is the initialiser; a coarse-to-fine,
scale-adjusting, trimmed point-to-point ICP is proposed on deterministic subsamples and kept only when it
improves the symmetric trimmed RMSE and stays within sanity bounds.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from rigor.eval.config import IcpConfig
from rigor.geometry.sim3 import Sim3, umeyama

log = logging.getLogger(__name__)


def linspace_subsample(points: np.ndarray, max_points: int) -> np.ndarray:
    """Deterministic subsample: rows at ``linspace`` indices over the input order. (N, 3) -> (<= max, 3)."""
    if len(points) <= max_points:
        return points
    return points[np.linspace(0, len(points) - 1, max_points).round().astype(np.int64)]


def trimmed_rmse(d: np.ndarray, percentile: float) -> float:
    """RMSE of the distances at or below their ``percentile``; NaN when empty."""
    if len(d) == 0:
        return math.nan
    keep = d[d <= np.percentile(d, percentile)]
    return float(np.sqrt(np.mean(keep * keep)))


def symmetric_trimmed_rmse(a: np.ndarray, b: np.ndarray, percentile: float = 80.0,
                           tree_a: cKDTree | None = None, tree_b: cKDTree | None = None) -> float:
    """Mean over both directions of the trimmed RMSE of nearest-neighbour distances (m)."""
    tree_a = tree_a or cKDTree(a)
    tree_b = tree_b or cKDTree(b)
    return 0.5 * (trimmed_rmse(tree_b.query(a, workers=-1)[0], percentile)
                  + trimmed_rmse(tree_a.query(b, workers=-1)[0], percentile))


def icp_scale(source: np.ndarray, target: np.ndarray, config: IcpConfig | None = None,
              tree: cKDTree | None = None) -> tuple[Sim3, int]:
    """Scale-adjusting trimmed point-to-point ICP. ``source`` (N, 3), ``target`` (M, 3), same frame.

    Per stage (max correspondence distance) and iteration: nearest neighbours in the target, pairs within the
    distance, then within the ``trim_percentile`` of those, Umeyama Sim(3), compose. A stage stops with fewer
    than ``min_pairs`` pairs or when the increment is negligible. Returns (S_target_source delta, iterations).
    """
    cfg = config or IcpConfig()
    tree = tree or cKDTree(target)
    S = Sim3.identity()
    n_iter = 0
    for max_d in cfg.max_correspondence_m:
        for _ in range(cfg.iterations_per_stage):
            moved = S.apply(source)
            d, idx = tree.query(moved, distance_upper_bound=max_d, workers=-1)
            ok = np.isfinite(d) & (d <= max_d)
            if ok.sum() < cfg.min_pairs:
                break
            ok &= d <= np.percentile(d[ok], cfg.trim_percentile)
            if ok.sum() < cfg.min_pairs:
                break
            delta = umeyama(moved[ok], target[idx[ok]], with_scale=True)
            S = delta @ S
            n_iter += 1
            if np.linalg.norm(delta.t) < 1e-5 and abs(delta.s - 1.0) < 1e-6:
                break
    return S, n_iter


def rotation_deg(R: np.ndarray) -> float:
    """Angle of a rotation matrix (degrees)."""
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))


@dataclass(frozen=True)
class Registration:
    """Outcome: ``S_gt_rec`` maps the reconstruction into the GT frame; ``selected`` 'trajectory' or 'icp'."""

    S_gt_rec: Sim3
    selected: str
    S_init: Sim3
    S_icp_delta: Sim3 | None = None
    rmse_init_m: float = math.nan
    rmse_icp_m: float = math.nan
    fitness_init: float = math.nan
    icp_iterations: int = 0
    icp_centroid_shift_m: float = math.nan
    icp_rotation_deg: float = math.nan
    reasons: tuple[str, ...] = field(default_factory=tuple)

    def to_json(self) -> dict:
        f = (lambda x: float(x) if math.isfinite(x) else None)
        return {"selected": self.selected, "S_gt_rec": self.S_gt_rec.to_json(), "S_init": self.S_init.to_json(),
                "S_icp_delta": self.S_icp_delta.to_json() if self.S_icp_delta else None,
                "rmse_init_m": f(self.rmse_init_m), "rmse_icp_m": f(self.rmse_icp_m),
                "fitness_init": f(self.fitness_init), "icp_iterations": self.icp_iterations,
                "icp_centroid_shift_m": f(self.icp_centroid_shift_m),
                "icp_rotation_deg": f(self.icp_rotation_deg), "rejection_reasons": list(self.reasons)}


def _rejections(cfg: IcpConfig, rmse0: float, rmse1: float, fitness: float, shift: float, rot: float,
                s: float) -> list[str]:
    """Reasons to keep the initialiser instead of the ICP result (empty: accept ICP)."""
    rel = (rmse0 - rmse1) / rmse0 if rmse0 > 0 else 0.0
    checks = [(rel >= cfg.min_rel_improvement, f"improvement {rel:.4f} < {cfg.min_rel_improvement}"),
              (rmse0 - rmse1 >= cfg.min_abs_improvement_m,
               f"improvement {rmse0 - rmse1:.2e} m < {cfg.min_abs_improvement_m} m"),
              (fitness >= cfg.min_fitness, f"fitness {fitness:.3f} < {cfg.min_fitness}"),
              (shift <= cfg.max_translation_m, f"centroid shift {shift:.3f} m > {cfg.max_translation_m}"),
              (rot <= cfg.max_rotation_deg, f"rotation {rot:.2f} deg > {cfg.max_rotation_deg}"),
              (cfg.scale_range[0] <= s <= cfg.scale_range[1], f"scale {s:.4f} outside {cfg.scale_range}")]
    return [msg for ok, msg in checks if not ok]


def register_cloud(rec_points: np.ndarray, gt_points: np.ndarray, S_init: Sim3,
                   config: IcpConfig | None = None) -> Registration:
    """Register ``rec_points`` (N, 3, reconstruction frame) onto ``gt_points`` (M, 3, GT frame, e.g. the ROI
    GT cloud), starting from ``S_init`` (GT <- reconstruction). Inputs are not modified."""
    cfg = config or IcpConfig()
    if not cfg.enabled:
        return Registration(S_init, "trajectory", S_init, reasons=("icp disabled",))
    src = S_init.apply(linspace_subsample(np.asarray(rec_points, np.float64), cfg.max_points))
    tgt = linspace_subsample(np.asarray(gt_points, np.float64), cfg.max_points)
    tree_t = cKDTree(tgt)
    fitness = float(np.mean(tree_t.query(src, workers=-1)[0] <= cfg.fitness_distance_m))
    rmse0 = symmetric_trimmed_rmse(src, tgt, cfg.trim_percentile, tree_b=tree_t)
    delta, n_iter = icp_scale(src, tgt, cfg, tree_t)
    moved = delta.apply(src)
    rmse1 = symmetric_trimmed_rmse(moved, tgt, cfg.trim_percentile, tree_b=tree_t)
    # Displacement of the source centroid, not |t|: |t| of a delta grows with the distance of the world
    # origin from the cloud (see docs/evaluation.md, "ICP sanity bounds").
    c = src.mean(axis=0)
    shift = float(np.linalg.norm(delta.apply(c) - c))
    rot = rotation_deg(delta.R)
    reasons = _rejections(cfg, rmse0, rmse1, fitness, shift, rot, delta.s)
    selected = "icp" if not reasons else "trajectory"
    log.info("registration: init rmse %.4f m, icp rmse %.4f m (%d it), selected %s %s", rmse0, rmse1, n_iter,
             selected, "; ".join(reasons))
    return Registration(delta @ S_init if selected == "icp" else S_init, selected, S_init, delta, rmse0, rmse1,
                        fitness, n_iter, shift, rot, tuple(reasons))
