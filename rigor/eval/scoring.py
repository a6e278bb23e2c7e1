"""The benchmark's scoring of a trajectory (Hilti-Trimble-Oxford 2026): strict coverage, the SLAM score and
the localization score, with the per-pose errors behind them.

Unlike the paper's association (:mod:`rigor.eval.association`, which interpolates the estimate across gaps
up to 0.75 s), the benchmark matches each ground-truth pose to the estimate *row* nearest in time and counts
it only within ``STRICT_TOLERANCE_S`` (10 ms): a 3 Hz trajectory covers about a tenth of a 30 Hz ground
truth, which is why ``frames.tum`` exists. The formula itself is :func:`rigor.eval.benchmark.benchmark_score`.

* SLAM: the estimate is fitted to the ground truth by one SE(3) (Umeyama without scale) over the matched
  pairs; the error is the 3D distance after the fit.
* Localization: the estimate is already in the ground truth's (floor-plan) frame; no alignment; the error
  is the distance in x and y only.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from rigor.core.records import JsonRecord
from rigor.eval.benchmark import benchmark_score
from rigor.eval.config import EvalError
from rigor.geometry.sim3 import Sim3, umeyama

STRICT_TOLERANCE_S = 0.01


def strict_match(est_times_s: np.ndarray, gt_times_s: np.ndarray,
                 tolerance_s: float = STRICT_TOLERANCE_S) -> np.ndarray:
    """For each GT time (G,), the index of the estimate row nearest in time if within ``tolerance_s``, else -1.
    ``est_times_s`` (N,) strictly increasing seconds. Returns (G,) int."""
    te = np.asarray(est_times_s, dtype=np.float64)
    tg = np.asarray(gt_times_s, dtype=np.float64)
    if len(te) == 0:
        return np.full(len(tg), -1)
    hi = np.clip(np.searchsorted(te, tg), 0, len(te) - 1)
    lo = np.clip(hi - 1, 0, len(te) - 1)
    nearest = np.where(np.abs(te[lo] - tg) <= np.abs(te[hi] - tg), lo, hi)
    return np.where(np.abs(te[nearest] - tg) <= tolerance_s + 1e-12, nearest, -1)


@dataclass(frozen=True)
class BenchmarkScore(JsonRecord):
    """One task's score over the eligible GT poses (``t >= ignore_before_s``).

    ``coverage_strict`` matched / eligible; ``score`` the benchmark formula (0 below 99 % coverage);
    ``rmse_m`` / ``mean_m`` over the matched poses (3D for SLAM, x-y for localization; NaN when none);
    ``S_gt_est`` the SE(3) fit (SLAM) or identity (localization). ``gt_times_s`` (G,) and ``errors_m`` (G,)
    (NaN where unmatched) stay out of the JSON; :func:`error_rows` writes them.
    """

    task: Literal["slam", "localization"]
    coverage_strict: float
    score: float
    rmse_m: float
    mean_m: float
    n_eligible: int
    n_matched: int
    S_gt_est: Sim3
    gt_times_s: np.ndarray = field(repr=False)
    errors_m: np.ndarray = field(repr=False)

    def to_json(self) -> dict:
        return {"task": self.task, "coverage_strict": self.coverage_strict, "score": self.score,
                "rmse_m": _finite(self.rmse_m), "mean_m": _finite(self.mean_m), "n_eligible": self.n_eligible,
                "n_matched": self.n_matched, "S_gt_est": self.S_gt_est.to_json()}


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def score_trajectory(task: Literal["slam", "localization"], est_times_s: np.ndarray, est_positions: np.ndarray,
                     gt_times_s: np.ndarray, gt_positions: np.ndarray,
                     ignore_before_s: float | None = None) -> BenchmarkScore:
    """Score an estimate (``est_times_s`` (N,), ``est_positions`` (N, 3), its frame) against GT (``gt_times_s``
    (G,), ``gt_positions`` (G, 3), metres) for the benchmark's ``task`` (see the module doc)."""
    tg = np.asarray(gt_times_s, dtype=np.float64)
    pg = np.asarray(gt_positions, dtype=np.float64)
    keep = np.ones(len(tg), bool) if ignore_before_s is None else tg >= ignore_before_s
    tg, pg = tg[keep], pg[keep]
    if len(tg) == 0:
        raise EvalError(f"no ground-truth pose at or after t = {ignore_before_s} s: check --ignore-before-s")
    idx = strict_match(est_times_s, tg)
    ok = idx >= 0
    pe = np.asarray(est_positions, dtype=np.float64)[idx[ok]]
    S = Sim3.identity()
    if task == "slam" and ok.sum() >= 3:
        S = umeyama(pe, pg[ok], with_scale=False)
    d = S.apply(pe) - pg[ok] if ok.any() else np.zeros((0, 3))
    if task == "localization":
        d = d[:, :2]
    e = np.linalg.norm(d, axis=1)
    coverage = float(ok.sum()) / len(tg)
    errors = np.full(len(tg), np.nan)
    errors[ok] = e
    rmse = float(np.sqrt(np.mean(e * e))) if len(e) else np.nan
    mean = float(np.mean(e)) if len(e) else np.nan
    aligned = task == "localization" or ok.sum() >= 3  # SLAM needs 3 pairs for its SE(3) fit
    score = benchmark_score(e, coverage) if aligned else 0.0
    return BenchmarkScore(task, coverage, score, rmse, mean, int(len(tg)), int(ok.sum()), S, tg, errors)


def error_rows(*scores: BenchmarkScore) -> list[dict]:
    """``errors.csv`` rows: one per eligible GT pose of the first score, a ``<task>_error_m`` column per score
    (empty where that task matched no estimate row within 10 ms)."""
    if not scores:
        return []
    base = scores[0].gt_times_s
    cols = []
    for s in scores:
        lookup = dict(zip(s.gt_times_s.tolist(), s.errors_m.tolist()))
        cols.append((f"{s.task}_error_m", lookup))
    rows = []
    for t in base.tolist():
        row = {"gt_timestamp_s": repr(float(t))}
        for name, lookup in cols:
            v = lookup.get(t, np.nan)
            row[name] = "" if not np.isfinite(v) else f"{v:.6f}"
        rows.append(row)
    return rows
