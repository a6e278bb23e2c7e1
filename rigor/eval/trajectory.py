"""Trajectory metrics of the paper (the authors' code): ATE after a rigid SE(3) fit without scale (and,
beside it, after a Sim(3) fit), and RPE over a 10 s horizon in the world frame."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rigor.core.records import JsonRecord
from rigor.eval.association import Association
from rigor.eval.config import EvalError, TrajectoryConfig
from rigor.geometry.sim3 import Sim3, umeyama


def _rmse(e: np.ndarray) -> float:
    """RMSE of (M, 3) error vectors; NaN when empty."""
    return float(np.sqrt(np.mean(np.sum(e * e, axis=1)))) if len(e) else math.nan


@dataclass(frozen=True)
class TrajectoryMetrics(JsonRecord):
    """ATE/RPE of one associated trajectory.

    ``S_gt_est_se3`` rigid fit (s = 1), ``S_gt_est_sim3`` similarity fit, both mapping the estimate into the GT
    frame; RMSEs in metres; ``rpe10_rmse_m`` NaN when no pair spans the horizon (null in JSON).
    """

    ate_rmse_m: float
    ate_sim3_rmse_m: float
    scale: float
    rpe10_rmse_m: float
    n_rpe_pairs: int
    coverage: float
    n_matched: int
    n_eligible: int
    S_gt_est_se3: Sim3
    S_gt_est_sim3: Sim3


def rpe_pairs(times_s: np.ndarray, horizon_s: float = 10.0, tolerance_s: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j) with ``j = argmin_k |t_k - (t_i + horizon)|`` (lowest index on ties), ``j > i`` and
    ``|t_j - t_i - horizon| <= tolerance``. ``times_s`` (M,) increasing. Returns two (P,) int arrays."""
    t = np.asarray(times_s, dtype=np.float64)
    if len(t) < 2:
        return np.zeros(0, int), np.zeros(0, int)
    target = t + horizon_s
    k = np.clip(np.searchsorted(t, target, side="left"), 1, len(t) - 1)
    left_nearer = np.abs(t[k - 1] - target) <= np.abs(t[k] - target)
    j = np.where(left_nearer, k - 1, k)
    i = np.arange(len(t))
    ok = (j > i) & (np.abs(t[j] - target) <= tolerance_s)
    return i[ok], j[ok]


def rpe_rmse(times_s: np.ndarray, est_aligned: np.ndarray, gt: np.ndarray, horizon_s: float = 10.0,
             tolerance_s: float = 0.05) -> tuple[float, int]:
    """World-frame RPE: RMSE over pairs of ``||(p_j - p_i) - (g_j - g_i)||``; ``est_aligned`` and ``gt``
    (M, 3) in the GT frame (m). Returns (rmse or NaN, number of pairs)."""
    i, j = rpe_pairs(times_s, horizon_s, tolerance_s)
    e = (est_aligned[j] - est_aligned[i]) - (gt[j] - gt[i])
    return _rmse(e), int(len(i))


def trajectory_metrics(assoc: Association, config: TrajectoryConfig | None = None) -> TrajectoryMetrics:
    """ATE (SE(3) and Sim(3) fits of the estimate onto GT over all matched samples) and RPE-10 s."""
    cfg = config or TrajectoryConfig()
    if assoc.n_matched < 3:
        raise EvalError(f"only {assoc.n_matched} of {assoc.n_eligible} ground-truth samples match the estimate "
                        "in time: check that both trajectories use the same clock (seconds)")
    S_se3 = umeyama(assoc.est, assoc.gt, with_scale=False)
    S_sim3 = umeyama(assoc.est, assoc.gt, with_scale=True)
    aligned = S_se3.apply(assoc.est)
    rpe, n_pairs = rpe_rmse(assoc.times_s, aligned, assoc.gt, cfg.rpe_horizon_s, cfg.rpe_tolerance_s)
    return TrajectoryMetrics(
        ate_rmse_m=_rmse(aligned - assoc.gt), ate_sim3_rmse_m=_rmse(S_sim3.apply(assoc.est) - assoc.gt),
        scale=float(S_sim3.s), rpe10_rmse_m=rpe, n_rpe_pairs=n_pairs, coverage=assoc.coverage,
        n_matched=assoc.n_matched, n_eligible=assoc.n_eligible, S_gt_est_se3=S_se3, S_gt_est_sim3=S_sim3)


@dataclass(frozen=True)
class PoseErrors:
    """Errors along the walk, in the GT frame after the rigid fit ``S_gt_est`` (the ATE's).

    ``times_s`` (M,) GT times of the matched samples; ``est_aligned`` / ``gt`` (M, 3) metres; ``ate_m`` (M,)
    ``||S est - gt||``; ``rpe_times_s`` (R,) start time of each RPE pair and ``rpe_m`` (R,) its error."""

    times_s: np.ndarray
    est_aligned: np.ndarray
    gt: np.ndarray
    ate_m: np.ndarray
    rpe_times_s: np.ndarray
    rpe_m: np.ndarray


def pose_errors(assoc: Association, S_gt_est: Sim3, config: TrajectoryConfig | None = None) -> PoseErrors:
    """Per-sample ATE and per-pair RPE (the terms whose RMSEs :func:`trajectory_metrics` reports)."""
    cfg = config or TrajectoryConfig()
    aligned = S_gt_est.apply(assoc.est)
    i, j = rpe_pairs(assoc.times_s, cfg.rpe_horizon_s, cfg.rpe_tolerance_s)
    rpe = np.linalg.norm((aligned[j] - aligned[i]) - (assoc.gt[j] - assoc.gt[i]), axis=1)
    return PoseErrors(assoc.times_s.copy(), aligned, assoc.gt.copy(), np.linalg.norm(aligned - assoc.gt, axis=1),
                      assoc.times_s[i], rpe)
