"""Cloud-to-cloud metrics (the authors' code; Tanks-and-Temples conventions): exact nearest-neighbour
distances both ways, Chamfer-L1 and precision / recall / F-score at thresholds (strictly below)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from rigor.eval.config import EvalError


def _key(tau_m: float) -> str:
    """0.25 -> '25', 0.05 -> '05' (centimetres, two digits)."""
    return f"{round(tau_m * 100):02d}"


@dataclass(frozen=True)
class CloudMetrics:
    """``cd_m`` = (accuracy + completeness) / 2 with accuracy = mean d(pred -> GT) and completeness =
    mean d(GT -> pred) (m); ``precision`` / ``recall`` / ``fscore`` map a threshold (m) to a fraction."""

    cd_m: float
    accuracy_m: float
    completeness_m: float
    hausdorff_m: float
    precision: dict
    recall: dict
    fscore: dict
    n_pred: int
    n_gt: int

    def to_json(self) -> dict:
        out = {"cd_m": self.cd_m, "accuracy_m": self.accuracy_m, "completeness_m": self.completeness_m,
               "hausdorff_m": self.hausdorff_m, "n_points_pred": self.n_pred, "n_points_gt": self.n_gt}
        for tau in sorted(self.precision):
            k = _key(tau)
            out[f"precision_{k}"] = self.precision[tau]
            out[f"recall_{k}"] = self.recall[tau]
            out[f"fscore_{k}"] = self.fscore[tau]
        return out


def nn_distances(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Exact distance from every point of ``a`` (N, 3) to its nearest neighbour in ``b`` (M, 3); (N,) m."""
    return cKDTree(np.asarray(b, np.float64)).query(np.asarray(a, np.float64), workers=-1)[0]


def fscore(p: float, r: float) -> float:
    """Harmonic mean, 0 when both are 0."""
    return 2.0 * p * r / (p + r) if p + r > 0 else 0.0


def cloud_metrics(pred: np.ndarray, gt: np.ndarray, thresholds_m=(0.05, 0.10, 0.25, 0.50)) -> CloudMetrics:
    """Metrics of a predicted cloud (N, 3) against a GT cloud (M, 3), both in the GT frame (m)."""
    pred = np.asarray(pred, np.float64)
    gt = np.asarray(gt, np.float64)
    if len(pred) == 0 or len(gt) == 0:
        raise EvalError(f"cannot compare clouds: {len(pred)} predicted and {len(gt)} GT points "
                        "(inside the region of interest)")
    d_pg = nn_distances(pred, gt)
    d_gp = nn_distances(gt, pred)
    acc, comp = float(d_pg.mean()), float(d_gp.mean())
    P = {float(t): float(np.mean(d_pg < t)) for t in thresholds_m}
    R = {float(t): float(np.mean(d_gp < t)) for t in thresholds_m}
    F = {t: fscore(P[t], R[t]) for t in P}
    haus = float(max(d_pg.max(), d_gp.max()))
    return CloudMetrics(0.5 * (acc + comp), acc, comp, haus, P, R, F, len(pred), len(gt))

