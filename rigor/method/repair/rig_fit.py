"""Virtual-rig fitting and validated single-view repair (paper §3.3, eq. 2-3; the authors' code).

The four views of a panorama share an optical centre and have known relative rotations ``Q_v``
(rigor.geometry.views.view_rotation), so a predictor's camera-to-block poses should satisfy
``C_v ≈ C`` and ``R_v ≈ U Q_v``. :func:`fit_rig` fits (C, U) on the full set, else on the best 3-view
subset; :func:`repair_block` replaces the single outlier view's pose by its consensus pose ``(U Q_v*, C)``
when the overlap check (:mod:`rigor.method.repair.overlap`) confirms the repair. Depth, confidence and K are never
changed, and the inliers keep their raw poses bit for bit.
"""
from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass, field
from itertools import combinations
from typing import Sequence

import numpy as np

from rigor.config.stages import RepairConfig
from rigor.core.prediction import BlockPrediction
from rigor.errors import PredictionError
from rigor.geometry.poses import pose_from_rt
from rigor.geometry.so3 import proj_so3, rotation_angle_deg
from rigor.geometry.views import N_VIEWS, view_rotations
from rigor.method.repair.overlap import OverlapCheck, validate_repair

log = logging.getLogger(__name__)

# Stage declaration (rigor/pipeline/stage_keys.py): bump VERSION when the output changes; the unit key
# covers every config section listed here.
VERSION = "1"
CONFIG_SECTIONS = ("repair",)


@dataclass(frozen=True)
class RigFit:
    """Result of fitting one panorama's four poses. ``center`` (3,) and ``U`` (3, 3) are the selected fit
    (the four-view fit when abstaining, for the report); residuals are of all four views against it;
    ``T_candidate`` (4, 4) is the consensus pose of ``candidate_view`` (3-view fits only)."""

    accepted: bool
    n_inliers: int
    inliers: tuple[int, ...]
    candidate_view: int | None
    T_candidate: np.ndarray | None
    center: np.ndarray
    U: np.ndarray
    residual_center_m: np.ndarray
    residual_rot_deg: np.ndarray
    tau_c_m: float
    tau_r_deg: float
    score: float
    reason: str = ""


MEDIAN_SAMPLES = 1 << 16


def center_threshold(depth: np.ndarray, cfg: RepairConfig) -> float:
    """``tau_c = center_depth_ratio x median`` of the finite positive depths (any shape), else the fallback.

    Above ``MEDIAN_SAMPLES`` pixels the median is taken over an evenly spaced subset (by index, no RNG):
    it scales a loose 5 % threshold, and the exact one was 3/4 of the repair stage's time."""
    d = np.asarray(depth).ravel()
    if d.size > MEDIAN_SAMPLES:
        d = d[_sample_index(d.size)]
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(d) & (d > 0)
    pos = d if ok.all() else d[ok]
    if pos.size == 0:
        return float(cfg.fallback_center_m)
    return float(cfg.center_depth_ratio * np.median(pos))


@functools.lru_cache(maxsize=16)
def _sample_index(size: int) -> np.ndarray:
    """The evenly spaced MEDIAN_SAMPLES indices of ``size`` values (read-only; cached per size)."""
    idx = (np.arange(MEDIAN_SAMPLES, dtype=np.int64) * size) // MEDIAN_SAMPLES
    idx.setflags(write=False)
    return idx


def _rows(a: np.ndarray, rows: list[int]) -> np.ndarray:
    """``a[rows]``; a view (no copy of the maps) when ``rows`` are consecutive, as for a panorama's views."""
    if rows == list(range(rows[0], rows[0] + len(rows))):
        return a[rows[0]:rows[0] + len(rows)]
    return a[rows]


def _subset_fit(C: np.ndarray, B: np.ndarray, subset: tuple[int, ...]):
    center = np.median(C[list(subset)], axis=0)  # per-axis median (mean of the middle two for 4)
    U = proj_so3(B[list(subset)].sum(axis=0))  # chordal mean
    e_c = np.linalg.norm(C - center, axis=1)
    e_r = rotation_angle_deg(U, B)
    return center, U, e_c, e_r


def fit_rig(T_cam: np.ndarray, depth: np.ndarray, cfg: RepairConfig) -> RigFit:
    """Fit the virtual rig to the poses of views 0..3 of one panorama.

    ``T_cam`` (4, 4, 4) camera-to-block poses of views 0..3 in order; ``depth`` (4, h, w) their z-depths
    (only for ``tau_c``). Subsets of size 4, then 3 (down to ``cfg.min_inliers``) are tried; a subset is
    valid when its members' centre residuals are <= tau_c and (if ``cfg.check_orientation``) their
    orientation residuals <= tau_r; the lowest score at the largest valid size wins (ties: first subset in
    lexicographic order). No valid subset: not accepted (abstain).
    """
    T = np.asarray(T_cam, dtype=np.float64)
    if T.shape != (N_VIEWS, 4, 4):
        raise PredictionError(f"fit_rig needs the (4, 4, 4) poses of one panorama, got {T.shape}")
    tau_c, tau_r = center_threshold(depth, cfg), float(cfg.rotation_deg)
    if not np.all(np.isfinite(T)):
        nan4 = np.full(N_VIEWS, np.nan)
        return RigFit(False, 0, (), None, None, np.full(3, np.nan), np.full((3, 3), np.nan), nan4, nan4,
                      tau_c, tau_r, math.nan, "non-finite poses")
    R = proj_so3(T[:, :3, :3])
    C = T[:, :3, 3]
    Q = view_rotations()
    B = proj_so3(R @ np.swapaxes(Q, -1, -2))  # base-orientation candidates B_v = R_v Q_v^T
    for size in range(N_VIEWS, cfg.min_inliers - 1, -1):
        best = None
        for subset in combinations(range(N_VIEWS), size):
            center, U, e_c, e_r = _subset_fit(C, B, subset)
            idx = list(subset)
            valid = np.all(e_c[idx] <= tau_c) and (not cfg.check_orientation or np.all(e_r[idx] <= tau_r))
            score = float(np.sum((e_c[idx] / tau_c) ** 2) + np.sum((e_r[idx] / tau_r) ** 2))
            if valid and (best is None or score < best[0]):
                best = (score, subset, center, U, e_c, e_r)
        if best is not None:
            score, subset, center, U, e_c, e_r = best
            cand = None if size == N_VIEWS else next(v for v in range(N_VIEWS) if v not in subset)
            T_cand = None if cand is None else pose_from_rt(U @ Q[cand], center)
            return RigFit(True, size, tuple(subset), cand, T_cand, center, U, e_c, e_r, tau_c, tau_r, score)
    center, U, e_c, e_r = _subset_fit(C, B, tuple(range(N_VIEWS)))
    score = float(np.sum((e_c / tau_c) ** 2) + np.sum((e_r / tau_r) ** 2))
    return RigFit(False, 0, (), None, None, center, U, e_c, e_r, tau_c, tau_r, score,
                  f"no valid subset of >= {cfg.min_inliers} views")


@dataclass(frozen=True)
class RigDecision:
    """What happened to one panorama of a block (one row of rig_repair.csv)."""

    pano_index: int
    eligible: bool
    accepted: bool = False
    n_inliers: int = 0
    inliers: tuple[int, ...] = ()
    candidate_view: int | None = None
    validated: bool | None = None  # None: no candidate, or validation off
    applied: bool = False
    residual_center_m: tuple[float, ...] = ()
    residual_rot_deg: tuple[float, ...] = ()
    tau_c_m: float = math.nan
    tau_r_deg: float = math.nan
    score: float = math.nan
    overlap: OverlapCheck | None = None
    reason: str = ""

    def to_row(self) -> dict:
        """Flat dict for a CSV (NaN/absent -> None)."""
        def num(x):
            return None if x is None or not math.isfinite(float(x)) else float(x)
        row = {"pano_index": self.pano_index, "eligible": self.eligible, "accepted": self.accepted,
               "n_inliers": self.n_inliers, "inliers": " ".join(map(str, self.inliers)),
               "candidate_view": self.candidate_view, "validated": self.validated, "applied": self.applied}
        for v in range(N_VIEWS):
            rc = self.residual_center_m[v] if len(self.residual_center_m) == N_VIEWS else None
            rr = self.residual_rot_deg[v] if len(self.residual_rot_deg) == N_VIEWS else None
            row[f"residual_center_m_v{v}"] = num(rc)
            row[f"residual_rot_deg_v{v}"] = num(rr)
        row.update(tau_c_m=num(self.tau_c_m), tau_r_deg=num(self.tau_r_deg), score=num(self.score))
        ov = self.overlap.to_json() if self.overlap is not None else {}
        for k in ("n_matches", "median_raw", "median_repaired", "p90_raw", "p90_repaired"):
            row[f"overlap_{k}"] = ov.get(k)
        row["reason"] = self.reason
        return row


@dataclass(frozen=True)
class RepairResult:
    """Repaired poses of a block, ``T_block_cam`` (N, 4, 4) (a new array), and one decision per panorama."""

    T_block_cam: np.ndarray
    decisions: tuple[RigDecision, ...]
    n_eligible: int = 0
    n_accepted: int = 0
    n_applied: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def acceptance_ratio(self) -> float:
        """Accepted (3- or 4-view fit) / max(eligible, 1); 0 with no eligible panorama (the authors' code)."""
        return self.n_accepted / max(self.n_eligible, 1)

    def rows(self) -> list[dict]:
        return [d.to_row() for d in self.decisions]


def _groups(view_ids: Sequence[int]) -> dict[int, dict[int, list[int]]]:
    """pano -> view index -> rows of the block, panoramas in order of first appearance."""
    groups: dict[int, dict[int, list[int]]] = {}
    for row, g in enumerate(view_ids):
        groups.setdefault(int(g) // N_VIEWS, {}).setdefault(int(g) % N_VIEWS, []).append(row)
    return groups


def _decide(pano: int, rows: list[int], pred: BlockPrediction, T_out: np.ndarray,
            cfg: RepairConfig) -> RigDecision:
    depth = _rows(pred.depth, rows)
    fit = fit_rig(pred.T_block_cam[rows], depth, cfg)
    base = dict(pano_index=pano, eligible=True, accepted=fit.accepted, n_inliers=fit.n_inliers,
                inliers=fit.inliers, candidate_view=fit.candidate_view,
                residual_center_m=tuple(map(float, fit.residual_center_m)),
                residual_rot_deg=tuple(map(float, fit.residual_rot_deg)), tau_c_m=fit.tau_c_m,
                tau_r_deg=fit.tau_r_deg, score=fit.score, reason=fit.reason)
    if fit.candidate_view is None:
        return RigDecision(**base)
    v = fit.candidate_view
    T_raw = pred.T_block_cam[rows]
    check, validated = None, None
    if cfg.validate_overlap:
        T_prop = T_raw.copy()
        T_prop[v] = fit.T_candidate
        check = validate_repair(depth, _rows(pred.conf, rows), pred.K[rows], T_raw, T_prop, v, cfg)
        validated = check.accepted
    applied = cfg.action == "repair" and validated is not False
    if applied:
        T_out[rows[v]] = fit.T_candidate
    return RigDecision(**base, validated=validated, applied=applied, overlap=check)


def repair_block(pred: BlockPrediction, view_ids: Sequence[int], cfg: RepairConfig) -> RepairResult:
    """Fit the rig of every complete panorama of a block and apply validated repairs.

    ``pred``: the block's prediction (N views); ``view_ids``: their N global ids ``g = 4 pano + v``.
    A panorama is eligible only when all four of its views are in the block exactly once; partial
    panoramas (window edges) are reported ineligible and left untouched. With ``cfg.action == "detect"``
    everything is fitted, validated and reported, and nothing changes. The input is never mutated.
    """
    if len(view_ids) != pred.n_views:
        raise PredictionError(f"repair_block got {len(view_ids)} view ids for {pred.n_views} predicted views")
    T_out = np.array(pred.T_block_cam, dtype=np.float64, copy=True)
    decisions = []
    for pano, views in _groups(view_ids).items():
        complete = sorted(views) == list(range(N_VIEWS)) and all(len(r) == 1 for r in views.values())
        if not complete:
            decisions.append(RigDecision(pano, False, reason=f"views {sorted(views)} of 0..3 in block"))
            continue
        decisions.append(_decide(pano, [views[v][0] for v in range(N_VIEWS)], pred, T_out, cfg))
    n_el = sum(d.eligible for d in decisions)
    n_acc = sum(d.accepted for d in decisions)
    n_app = sum(d.applied for d in decisions)
    log.debug("rig repair: %d eligible, %d accepted, %d applied", n_el, n_acc, n_app)
    return RepairResult(T_out, tuple(decisions), n_el, n_acc, n_app)
