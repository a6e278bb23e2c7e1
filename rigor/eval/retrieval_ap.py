"""The paper's retrieval ablation metric (§4.3): panorama-pair AP and recall at 99 % precision against
ground-truth positions (positives <= 1.5 m, negatives >= 3 m, gap >= 80; in-between pairs ignored).
Scores come from :func:`rigor.core.descriptor_scores.pair_scores`."""
from __future__ import annotations

import numpy as np

from rigor.core.descriptor_scores import pair_scores
from rigor.errors import RigorError


def average_precision(scores: np.ndarray, labels: np.ndarray) -> float:
    """Non-interpolated AP of a ranking: mean over positives of the precision at their rank.

    ``scores`` (M,) float (NaN ranks last), ``labels`` (M,) bool. Ties are broken by input order (stable).
    Returns NaN when there is no positive."""
    precision, recall, labels = _pr_curve(scores, labels)
    if labels.sum() == 0:
        return float("nan")
    return float(precision[labels].sum() / labels.sum())


def recall_at_precision(scores: np.ndarray, labels: np.ndarray, precision: float = 0.99) -> float:
    """Highest recall over the ranking's cut-offs whose precision is >= ``precision`` (0 if none; NaN if no
    positive)."""
    prec, rec, labels = _pr_curve(scores, labels)
    if labels.sum() == 0:
        return float("nan")
    ok = prec >= precision
    return float(rec[ok].max()) if ok.any() else 0.0


def _pr_curve(scores: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    s = np.asarray(scores, dtype=np.float64)
    y = np.asarray(labels, dtype=bool)
    if s.shape != y.shape or s.ndim != 1:
        raise RigorError(f"scores and labels must be matching 1-D arrays, got {s.shape} and {y.shape}")
    order = np.argsort(-np.where(np.isfinite(s), s, -np.inf), kind="stable")
    y = y[order]
    tp = np.cumsum(y)
    precision = tp / np.arange(1, len(y) + 1)
    recall = tp / max(int(y.sum()), 1)
    return precision, recall, y


def retrieval_pairs(positions: np.ndarray, min_gap: int = 80, pos_m: float = 1.5,
                    neg_m: float = 3.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Evaluable panorama pairs t < s with ``s - t >= min_gap``: positives within ``pos_m`` metres, negatives
    beyond ``neg_m``; pairs in between are ignored. ``positions`` (P, 3) metres (ground-truth rig centres).
    Returns (t, s, label) arrays."""
    X = np.asarray(positions, dtype=np.float64)
    t, s = np.triu_indices(len(X), k=max(min_gap, 1))
    d = np.linalg.norm(X[t] - X[s], axis=1)
    keep = (d <= pos_m) | (d >= neg_m)
    return t[keep], s[keep], d[keep] <= pos_m


def retrieval_ap(desc: np.ndarray, positions: np.ndarray, mode: str, min_gap: int = 80) -> dict:
    """Pair AP and recall at 99 % precision of ``mode`` ("cyclic" | "single_view") on ground-truth labels.
    ``desc`` (P, 4, D), ``positions`` (P, 3) metres. Returns ``{"ap", "recall_at_p99", "n_pos", "n_neg"}``."""
    t, s, y = retrieval_pairs(positions, min_gap)
    sc = pair_scores(desc, mode)[t, s]
    return {"ap": average_precision(sc, y), "recall_at_p99": recall_at_precision(sc, y, 0.99),
            "n_pos": int(y.sum()), "n_neg": int((~y).sum())}
