"""Robust similarity fits between corresponding point sets (paper §3.3; the authors' code): the weighted
rms-ratio / Umeyama fit and its Huber IRLS refinement, shared by sequential alignment (rigor/method/align.py) and
loop attachment (rigor/method/loops/verify.py).

``src``/``dst`` are (M, 3) points with ``dst ≈ s R src + t``; internally the IRLS works on (3, M) copies
(contiguous rows keep numpy's reductions fast) and writes every 3-term sum in the order of
``einsum("ij,ij->i")``, so results are bit-identical to the (M, 3) formulas (tests/method/test_method_speed_paths.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from rigor.config.stages import AlignConfig
from rigor.core.records import JsonRecord
from rigor.errors import RigorError
from rigor.geometry.sim3 import Sim3, umeyama
from rigor.geometry.so3 import rotation_angle_deg

ROTATION_STEP_TOL_DEG = 0.1  # IRLS parameter-step convergence: rotation change below this (the authors' code)


class AlignmentError(RigorError):
    """A similarity fit is degenerate (no weight, no spread, non-finite values)."""


@dataclass(frozen=True)
class AlignResult(JsonRecord):
    """Outcome of aligning two blocks. ``S`` maps the source (next block) frame into the target
    (previous block) frame; ``mean_error_m`` is the plain mean residual ``|dst - S src|`` over the used
    points (block units, about metres), NaN where nothing was measured (null in JSON); ``spread_m`` the
    weighted RMS distance of the target points from their weighted centroid (the fit's lever arm; the pose
    graph's information model), NaN where unknown."""

    S: Sim3
    mean_error_m: float
    n_points: int
    iterations: int
    method: Literal["points", "poses", "identity"]
    ok: bool
    reason: str
    spread_m: float = math.nan


def weighted_sim3(src: np.ndarray, dst: np.ndarray, w: np.ndarray,
                  estimator: Literal["rms_ratio", "umeyama"] = "rms_ratio") -> Sim3:
    """Weighted similarity with ``dst ≈ s R src + t``.

    ``src``, ``dst``: (M, 3) float, ``w``: (M,) >= 0. ``rms_ratio`` (the authors' code, default): ``s`` = ratio of
    the weighted RMS spreads about the weighted means, then Kabsch rotation of the scaled centred source
    onto the centred target. ``umeyama``: the least-squares scale (rigor.geometry.sim3.umeyama).
    Raises :class:`AlignmentError` on zero/non-finite weight or a source without spread.
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or w.shape != src.shape[:1]:
        raise AlignmentError(f"weighted_sim3 needs (M,3), (M,3), (M,), got {src.shape}, {dst.shape}, {w.shape}")
    return _fit(src, dst, np.ascontiguousarray(src.T), np.ascontiguousarray(dst.T), w, estimator)


def _fit(src: np.ndarray, dst: np.ndarray, src_t: np.ndarray, dst_t: np.ndarray, w: np.ndarray,
         estimator: str) -> Sim3:
    """:func:`weighted_sim3` on checked shapes, with the (3, M) copies ``src_t``, ``dst_t`` made once."""
    W = float(w.sum())
    if len(src) < 3 or not math.isfinite(W) or W <= 0:
        raise AlignmentError(f"weighted_sim3 needs >= 3 points with positive weight (got {len(src)}, sum {W})")
    if estimator == "umeyama":
        try:
            S = umeyama(src, dst, w)
        except ValueError as e:  # pragma: no cover - guarded above
            raise AlignmentError(str(e)) from e
        return checked_sim3(S)
    if estimator != "rms_ratio":
        raise AlignmentError(f"unknown scale estimator {estimator!r}; use 'rms_ratio' or 'umeyama'")
    return _rms_ratio_fit(src, dst, src_t, dst_t, w, W)


def _rms_ratio_fit(src: np.ndarray, dst: np.ndarray, src_t: np.ndarray, dst_t: np.ndarray, w: np.ndarray,
                   W: float) -> Sim3:
    """The ``rms_ratio`` fit of :func:`weighted_sim3` given the points both as (M, 3) rows and as (3, M)
    coordinate rows ``src_t``, ``dst_t`` (the element-wise work runs on the latter: numpy is slow on a
    length-3 last axis)."""
    wn = w / W
    mu_s, mu_d = wn @ src, wn @ dst
    xs, xd = src_t - mu_s[:, None], dst_t - mu_d[:, None]
    var_s = float(wn @ (xs * xs).sum(axis=0))
    var_d = float(wn @ (xd * xd).sum(axis=0))
    if not var_s > 0 or not var_d > 0:
        raise AlignmentError(f"weighted_sim3: degenerate point spread (var_src={var_s}, var_dst={var_d})")
    s = math.sqrt(var_d / var_s)
    H = np.multiply(xs, wn, out=xs) @ xd.T  # sum w (src - mu_s)(dst - mu_d)^T, 3x3 (scale does not change R)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0])
    R = Vt.T @ D @ U.T
    return checked_sim3(Sim3(s, R, mu_d - s * R @ mu_s))


def checked_sim3(S: Sim3) -> Sim3:
    """``S`` itself; raises :class:`AlignmentError` unless its scale is finite and positive and R, t finite."""
    if not (math.isfinite(S.s) and S.s > 0 and np.all(np.isfinite(S.R)) and np.all(np.isfinite(S.t))):
        raise AlignmentError(f"similarity fit is not finite (s={S.s})")
    return S


def _residuals(S: Sim3, src_t: np.ndarray, dst_t: np.ndarray) -> np.ndarray:
    """|dst - S src| per point (M,) from (3, M) coordinate rows (same values as the (M, 3) product)."""
    diff = (S.s * S.R) @ src_t
    np.subtract(dst_t, diff, out=diff)
    diff -= S.t[:, None]
    return np.sqrt((diff * diff).sum(axis=0))


def _huber_energy(r: np.ndarray, wn: np.ndarray, delta: float) -> float:
    """``wn @ where(r <= delta, 0.5 r², delta (r - delta / 2))``, the linear branch evaluated only where it
    applies (the same values: most residuals are inliers)."""
    rho = 0.5 * r
    rho *= r  # (0.5 r) r, the order of the one-line expression
    out = np.flatnonzero(r > delta)  # NaN residuals stay NaN either way
    if len(out):
        rho[out] = delta * (r[out] - 0.5 * delta)
    return float(wn @ rho)


def irls_sim3(src: np.ndarray, dst: np.ndarray, w: np.ndarray, cfg: AlignConfig) -> AlignResult:
    """Huber IRLS around :func:`weighted_sim3` (the authors' code: delta, max_iters, tol).

    Each iteration reweights by ``h = 1`` if ``r <= delta`` else ``delta / r`` and refits. It stops when
    the step is tiny (``|ds| + |dt| < tol`` and rotation change < 0.1°) or the Huber energy changes by less
    than ``tol x E``. Unlike the reference, which discards the final refit, the returned estimate is the
    iterate with the lowest Huber energy (the last one unless the non-least-squares rms-ratio step
    increased it). Raises :class:`AlignmentError` if the initial fit is degenerate.
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or w.shape != src.shape[:1]:
        raise AlignmentError(f"weighted_sim3 needs (M,3), (M,3), (M,), got {src.shape}, {dst.shape}, {w.shape}")
    src_t, dst_t = np.ascontiguousarray(src.T), np.ascontiguousarray(dst.T)
    S = _fit(src, dst, src_t, dst_t, w, cfg.scale_estimator)  # = weighted_sim3, its (3, M) copies made once
    wn = w / w.sum()
    r = _residuals(S, src_t, dst_t)
    E = _huber_energy(r, wn, cfg.huber_delta_m)
    best_S, best_E, best_r = S, E, r
    iters = 0
    for iters in range(1, cfg.max_iters + 1):
        # = where(r <= delta, 1, delta / max(r, 1e-300)): delta / r >= 1 exactly when r <= delta
        h = np.maximum(r, 1e-300)
        np.minimum(np.divide(cfg.huber_delta_m, h, out=h), 1.0, out=h)
        try:
            S_new = _fit(src, dst, src_t, dst_t, w * h, cfg.scale_estimator)
        except AlignmentError:
            break  # reweighting emptied the fit: keep the best estimate so far
        r_new = _residuals(S_new, src_t, dst_t)
        E_new = _huber_energy(r_new, wn, cfg.huber_delta_m)
        step = abs(S_new.s - S.s) + float(np.linalg.norm(S_new.t - S.t))
        small = step < cfg.tol and float(rotation_angle_deg(S.R, S_new.R)) < ROTATION_STEP_TOL_DEG
        converged = small or abs(E_new - E) < cfg.tol * E
        S, r, E = S_new, r_new, E_new
        if E < best_E:
            best_S, best_E, best_r = S, E, r
        if converged:
            break
    mu_d = dst_t @ wn
    x = dst_t - mu_d[:, None]
    spread = math.sqrt(float(wn @ (x * x).sum(axis=0)))
    return AlignResult(best_S, float(best_r.mean()), len(src), iters, "points", True, "", spread)
