"""Dense cross-side agreement of a joint loop prediction (paper §3.4; reference §7 item 5).

Both sides' points are in the joint frame J, with **no registration** between them: a joint prediction
supplies the shared frame, whereas ICP could force distinct look-alike corridors to agree. Per side:
deterministic even preselection, confidence filter and quantile, voxels (highest confidence wins), even cap.
Then nearest neighbours both ways (exact, cKDTree): overlap fractions, mutual pairs, trimmed RMSE, median.
The structure check (issue 15 item 4, ``structure_check``) also requires the overlap fractions of the points
off each side's dominant planes (floor, ceiling, large walls; sequential RANSAC,
:mod:`rigor.method.loops.dominant_planes`): a plane looks alike from every place of a building, so two sides
agree on their floor and ceiling however wrong the placement is, whereas columns, edges, openings and clutter
are where they are. Distances are in the joint frame's units (about metres for a metric predictor).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from rigor.config.stages import CrossSideConfig
from rigor.core.records import JsonRecord
from rigor.method.loops.dominant_planes import dominant_planes


@dataclass(frozen=True)
class CrossSideResult(JsonRecord):
    """Diagnostics of the cross-side check; ``status`` "ok", "insufficient_points", "insufficient_structure" or
    "not_run". The reference statistics compare every selected point (``n_points_*``); the structure check
    (``structure_*``) only the ``n_structure_*`` points off the ``n_planes_*`` dominant planes (zero without
    it). Float fields are NaN when not computed; ``to_json`` writes them as null, in this field order
    (rigor.core.records)."""

    status: str
    n_candidates_a: int = 0
    n_candidates_b: int = 0
    n_points_a: int = 0
    n_points_b: int = 0
    overlap_ab: float = math.nan
    overlap_ba: float = math.nan
    mutual_count: int = 0
    mutual_rmse_m: float = math.nan
    mutual_median_m: float = math.nan
    symmetric_rmse_m: float = math.nan
    directed_rmse_ab_m: float = math.nan
    directed_rmse_ba_m: float = math.nan
    n_planes_a: int = 0
    n_planes_b: int = 0
    n_structure_a: int = 0
    n_structure_b: int = 0
    structure_overlap_ab: float = math.nan
    structure_overlap_ba: float = math.nan

    @staticmethod
    def not_run() -> "CrossSideResult":
        return CrossSideResult("not_run")


def even_indices(n: int, limit: int) -> np.ndarray:
    """Evenly spaced indices ``i * n // limit`` for i < limit (all of 0..n-1 if n <= limit)."""
    if n <= limit:
        return np.arange(n)
    return np.arange(limit, dtype=np.int64) * n // limit


def select_side(points: np.ndarray, conf: np.ndarray, cfg: CrossSideConfig) -> tuple[np.ndarray, int]:
    """One side's point set: (M, 3) float64 (M <= cfg.max_points) and the preselected candidate count.

    ``points`` (N, 3) in J, ``conf`` (N,) float."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    conf = np.asarray(conf, dtype=np.float64).reshape(-1)
    limit = cfg.max_points * cfg.preselect_factor
    n_pre = min(len(points), limit)
    p, c = (points, conf) if len(points) <= limit else (points[even_indices(len(points), limit)],
                                                         conf[even_indices(len(points), limit)])
    ok = np.isfinite(c) & (c > cfg.min_confidence)
    for i in range(3):  # = isfinite(p).all(axis=1), a column at a time
        ok &= np.isfinite(p[:, i])
    p, c = p[ok], c[ok]
    if len(c) == 0:
        return p, n_pre
    keep = c >= np.quantile(c, cfg.confidence_quantile)
    p, c = p[keep], c[keep]
    vox = np.floor(p / cfg.voxel_m).astype(np.int64)
    key = _voxel_order_key(vox)
    if key is None:  # a voxel grid too large for one int64 key: the same order from the three coordinates
        order = np.lexsort((-c, vox[:, 2], vox[:, 1], vox[:, 0]))
        v_sorted = vox[order]
        first = np.ones(len(order), dtype=bool)
        first[1:] = np.any(v_sorted[1:] != v_sorted[:-1], axis=1)
    else:  # voxels lexicographic, best confidence first (lexsort is stable: the same order as above)
        order = np.lexsort((-c, key))
        k_sorted = key[order]
        first = np.r_[True, k_sorted[1:] != k_sorted[:-1]]
    p = p[order[first]]
    return p[even_indices(len(p), cfg.max_points)], n_pre


def _voxel_order_key(vox: np.ndarray) -> np.ndarray | None:
    """(M,) int64 keys ordered like the rows (x, y, z) of ``vox`` (M, 3) int64 lexicographically, or None
    when the grid's extent does not fit in one int64."""
    lo, hi = vox.min(axis=0), vox.max(axis=0)
    dims = (hi - lo + 1).astype(np.float64)
    if float(np.prod(dims)) >= 2.0 ** 62:
        return None
    d = (hi - lo + 1).astype(np.int64)
    return ((vox[:, 0] - lo[0]) * d[1] + (vox[:, 1] - lo[1])) * d[2] + (vox[:, 2] - lo[2])


def structure_points(points: np.ndarray, cfg: CrossSideConfig) -> tuple[np.ndarray, int]:
    """The points (M, 3) of a selected side off its dominant planes, and how many planes were left out."""
    planar, n_planes = dominant_planes(points, cfg.plane_max_count, cfg.plane_min_fraction, cfg.plane_distance_m,
                                       cfg.plane_hypotheses, seed=cfg.plane_seed)
    return points[~planar], n_planes


def _trimmed_rmse(d: np.ndarray, q: float) -> float:
    if len(d) == 0:
        return math.nan
    d = d[d <= np.quantile(d, q)]
    return float(np.sqrt(np.mean(d * d)))


def _agreement(pa: np.ndarray, pb: np.ndarray, cfg: CrossSideConfig) -> dict:
    """The reference statistics of two point sets: overlaps, mutual pairs, trimmed RMSEs, median."""
    d_ab, i_ab = cKDTree(pb).query(pa, k=1)
    d_ba, i_ba = cKDTree(pa).query(pb, k=1)
    mutual = i_ba[i_ab] == np.arange(len(pa))
    dm = d_ab[mutual]
    return dict(overlap_ab=float(np.mean(d_ab <= cfg.overlap_distance_m)),
                overlap_ba=float(np.mean(d_ba <= cfg.overlap_distance_m)),
                mutual_count=int(mutual.sum()),
                mutual_rmse_m=_trimmed_rmse(dm, cfg.trim_quantile),
                mutual_median_m=float(np.median(dm)) if len(dm) else math.nan,
                symmetric_rmse_m=_trimmed_rmse(np.concatenate([d_ab, d_ba]), cfg.trim_quantile),
                directed_rmse_ab_m=_trimmed_rmse(d_ab, cfg.trim_quantile),
                directed_rmse_ba_m=_trimmed_rmse(d_ba, cfg.trim_quantile))


def _structure_agreement(pa: np.ndarray, pb: np.ndarray, cfg: CrossSideConfig) -> tuple[str, dict]:
    """Status and fields of the structure check: planes left out per side, then the overlap fractions."""
    (sa, ka), (sb, kb) = structure_points(pa, cfg), structure_points(pb, cfg)
    out = dict(n_planes_a=ka, n_planes_b=kb, n_structure_a=len(sa), n_structure_b=len(sb))
    if min(len(sa), len(sb)) < cfg.min_structure_points:
        return "insufficient_structure", out
    d_ab, _ = cKDTree(sb).query(sa, k=1, distance_upper_bound=cfg.overlap_distance_m)
    d_ba, _ = cKDTree(sa).query(sb, k=1, distance_upper_bound=cfg.overlap_distance_m)
    out.update(structure_overlap_ab=float(np.mean(np.isfinite(d_ab))),
               structure_overlap_ba=float(np.mean(np.isfinite(d_ba))))
    return "ok", out


def cross_side_check(points_a: np.ndarray, conf_a: np.ndarray, points_b: np.ndarray, conf_b: np.ndarray,
                     cfg: CrossSideConfig) -> CrossSideResult:
    """Agreement of the two sides of a joint prediction, both in the joint frame J.

    ``points_*`` (N, 3) float, ``conf_*`` (N,) float (flattened point maps; masked pixels have conf 0).
    Fewer than ``cfg.min_points`` selected points on a side gives status "insufficient_points"; with
    ``cfg.structure_check``, fewer than ``cfg.min_structure_points`` off the planes "insufficient_structure"
    (the reference statistics are still computed)."""
    pa, na = select_side(points_a, conf_a, cfg)
    pb, nb = select_side(points_b, conf_b, cfg)
    counts = dict(n_candidates_a=na, n_candidates_b=nb, n_points_a=len(pa), n_points_b=len(pb))
    if len(pa) < cfg.min_points or len(pb) < cfg.min_points:
        return CrossSideResult("insufficient_points", **counts)
    status, structure = _structure_agreement(pa, pb, cfg) if cfg.structure_check else ("ok", {})
    return CrossSideResult(status, **counts, **_agreement(pa, pb, cfg), **structure)


def passes(result: CrossSideResult, cfg: CrossSideConfig) -> list[str]:
    """Reasons the check fails, in a fixed order (empty = pass): the reference checks, then with
    ``cfg.structure_check`` the structure overlaps (``cross_side_structure`` when a side has too little
    structure off its planes). Other non-"ok" data fails closed with ``cross_side_data``; NaN metrics fail
    their test."""
    if result.status not in ("ok", "insufficient_structure"):
        return ["cross_side_data"]
    checks = [("cross_side_mutual_count", result.mutual_count >= cfg.min_mutual),
              ("cross_side_mutual_rmse", result.mutual_rmse_m <= cfg.max_mutual_rmse_m),
              ("cross_side_mutual_median", result.mutual_median_m <= cfg.max_mutual_median_m),
              ("cross_side_overlap_ab", result.overlap_ab >= cfg.min_overlap),
              ("cross_side_overlap_ba", result.overlap_ba >= cfg.min_overlap)]
    if cfg.structure_check and result.status == "insufficient_structure":
        checks.append(("cross_side_structure", False))
    elif cfg.structure_check:
        checks += [("cross_side_structure_overlap_ab", result.structure_overlap_ab >= cfg.min_structure_overlap),
                   ("cross_side_structure_overlap_ba", result.structure_overlap_ba >= cfg.min_structure_overlap)]
    return [name for name, ok in checks if not ok]
