"""Timestamp association of an estimated trajectory to ground truth (the authors' code).

For every eligible GT time inside the estimate's time span, the estimate is interpolated linearly per axis
between its bracketing samples, if they match exactly or are at most ``max_gap_s`` apart. Positions are in
their own (estimate / GT) world frames; nothing is aligned here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rigor.eval.config import AssociationConfig, EvalError


@dataclass(frozen=True)
class Association:
    """Matched samples.

    ``times_s`` (M,) float64 GT times; ``est`` (M, 3) interpolated estimate positions (estimate frame, its
    units); ``gt`` (M, 3) GT positions (GT frame, m); ``n_eligible`` GT samples considered.
    """

    times_s: np.ndarray
    est: np.ndarray
    gt: np.ndarray
    n_eligible: int

    @property
    def n_matched(self) -> int:
        return int(len(self.times_s))

    @property
    def coverage(self) -> float:
        """Matched / eligible GT samples (0 when nothing is eligible)."""
        return self.n_matched / self.n_eligible if self.n_eligible else 0.0

    def to_json(self) -> dict:
        return {"n_eligible": self.n_eligible, "n_matched": self.n_matched, "coverage": self.coverage}


def _check(times: np.ndarray, pos: np.ndarray, what: str) -> None:
    if times.ndim != 1 or pos.shape != (len(times), 3):
        raise EvalError(f"{what}: expected times (N,) and positions (N, 3), got {times.shape} and {pos.shape}")
    if len(times) and np.any(np.diff(times) <= 0):
        raise EvalError(f"{what}: timestamps must be strictly increasing")


def associate(est_times_s: np.ndarray, est_positions: np.ndarray, gt_times_s: np.ndarray,
              gt_positions: np.ndarray, config: AssociationConfig | None = None) -> Association:
    """Associate by time with linear interpolation of the estimate.

    ``est_times_s`` (N,), ``est_positions`` (N, 3); ``gt_times_s`` (G,), ``gt_positions`` (G, 3); float64
    seconds / metres. Eligible GT samples: ``t >= ignore_before_s`` (all if None). A sample is matched iff
    ``t`` lies in ``[t_est_first, t_est_last]`` and either an estimate time is within ``exact_tol_s`` of it
    or its bracketing estimate times are at most ``max_gap_s`` apart.
    """
    cfg = config or AssociationConfig()
    te = np.asarray(est_times_s, dtype=np.float64)
    pe = np.asarray(est_positions, dtype=np.float64)
    tg = np.asarray(gt_times_s, dtype=np.float64)
    pg = np.asarray(gt_positions, dtype=np.float64)
    _check(te, pe, "estimate")
    _check(tg, pg, "ground truth")
    eligible = np.ones(len(tg), bool) if cfg.ignore_before_s is None else tg >= cfg.ignore_before_s
    tg, pg = tg[eligible], pg[eligible]
    if len(te) == 0 or len(tg) == 0:
        return Association(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), int(len(tg)))
    tol = cfg.exact_tol_s
    inside = (tg >= te[0] - tol) & (tg <= te[-1] + tol)
    hi = np.clip(np.searchsorted(te, tg, side="left"), 0, len(te) - 1)
    lo = np.clip(hi - 1, 0, len(te) - 1)
    exact_hi = np.abs(te[hi] - tg) < tol
    exact_lo = np.abs(te[lo] - tg) < tol
    exact = exact_hi | exact_lo
    gap = te[hi] - te[lo]
    matched = inside & (exact | ((hi > lo) & (gap <= cfg.max_gap_s)))
    w = np.where(hi > lo, (tg - te[lo]) / np.where(gap > 0, gap, 1.0), 0.0)
    interp = pe[lo] + np.clip(w, 0.0, 1.0)[:, None] * (pe[hi] - pe[lo])
    est = np.where(exact_hi[:, None], pe[hi], np.where(exact_lo[:, None], pe[lo], interp))
    return Association(tg[matched].copy(), est[matched], pg[matched].copy(), int(len(tg)))
