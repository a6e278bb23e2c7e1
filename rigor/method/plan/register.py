"""Robust 2D rigid registration (x, y, yaw) of a wall slice to a plan's distance field, coarse to fine.

A placement ``(theta, t)`` maps a slice point ``p`` (2,) to ``R(theta) (p - pivot) + pivot + t`` (map metres,
yaw counter-clockwise about +z). Coarse: every yaw of a grid, every translation of a grid at once (FFT
correlation of the slice's occupied cells with the truncated cost). Fine: the best separated coarse minima
are refined by least squares on the bilinear distance with a Cauchy loss, so slice points with no wall in the
plan (clutter) and plan walls with no points (not built yet) cost little. The fit is refused when it is
ambiguous: a *different* answer (slice centre moved by > separation, or yaw) scores nearly as well.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal

from rigor.config.localize import LocalizeConfig
from rigor.core.records import JsonRecord
from rigor.errors import RigorError
from rigor.method.plan.field import PlanField


class PlanFitError(RigorError):
    """The wall slice does not register to the floor plan unambiguously."""


@dataclass(frozen=True)
class Placement(JsonRecord):
    """One fit: yaw ``theta_rad``, translation ``t_m`` (2,), ``score`` = 1 - mean truncated cost (fine field),
    ``inliers`` = fraction of points within ``inlier_m`` of a wall, ``cov`` (3, 3) of (tx, ty, theta) or None."""

    theta_rad: float
    t_m: tuple[float, float]
    score: float
    inliers: float
    cov: tuple[tuple[float, ...], ...] | None = None


def rot2(theta: float) -> np.ndarray:
    """(2, 2) counter-clockwise rotation by ``theta`` radians."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def place(pts: np.ndarray, pivot: np.ndarray, theta: float, t: np.ndarray) -> np.ndarray:
    """``R(theta) (pts - pivot) + pivot + t`` for pts (N, 2)."""
    return (pts - pivot) @ rot2(theta).T + pivot + np.asarray(t)


def coarse_volume(field: PlanField, pts: np.ndarray, pivot: np.ndarray, yaws: np.ndarray,
                  radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean truncated cost (Y, 2n+1, 2n+1) of every yaw and translation ``(row, col) offset x cell`` with
    ``n = radius / cell``; returns (volume, translation offsets (2n+1,) metres). Points are snapped to cells."""
    n = max(1, int(round(radius_m / field.cell_m)))
    C = np.pad(field.cost, n, constant_values=1.0)
    vol = np.ones((len(yaws), 2 * n + 1, 2 * n + 1))
    for a, th in enumerate(yaws):
        rc = np.floor(field.cells(place(pts, pivot, th, np.zeros(2))) + 0.5).astype(int) + n
        ok = (rc >= n).all(1) & (rc[:, 0] < C.shape[0] - n) & (rc[:, 1] < C.shape[1] - n)
        rc = rc[ok]
        if len(rc) == 0:
            continue
        lo, hi = rc.min(0), rc.max(0)
        H = np.zeros(tuple(hi - lo + 1))
        H[rc[:, 0] - lo[0], rc[:, 1] - lo[1]] = 1.0  # occupied cells count once
        win = C[lo[0] - n:hi[0] + n + 1, lo[1] - n:hi[1] + n + 1]
        vol[a] = signal.correlate(win, H, mode="valid", method="fft") / H.sum()
    return vol, (np.arange(2 * n + 1) - n) * field.cell_m


def _separated(a: tuple, b: tuple, centre: np.ndarray, pivot: np.ndarray, cfg: LocalizeConfig) -> bool:
    dyaw = abs((a[0] - b[0] + np.pi) % (2 * np.pi) - np.pi)
    ca, cb = place(centre[None], pivot, a[0], a[1])[0], place(centre[None], pivot, b[0], b[1])[0]
    return bool(np.linalg.norm(ca - cb) > cfg.separation_m or np.degrees(dyaw) > cfg.separation_deg)


def coarse_candidates(vol: np.ndarray, yaws: np.ndarray, offs: np.ndarray, centre: np.ndarray,
                      pivot: np.ndarray, cfg: LocalizeConfig, pool: int = 20000) -> list[tuple[float, np.ndarray]]:
    """Up to ``cfg.candidates`` lowest placements of ``vol`` (among its ``pool`` lowest), pairwise separated
    (slice centre > ``separation_m`` apart or yaw > ``separation_deg``); (theta, t (2,))."""
    order = np.argsort(vol, axis=None)[:pool]
    a, r, c = np.unravel_index(order, vol.shape)
    th, t = yaws[a], np.c_[offs[c], offs[r]]
    d = centre - pivot
    ctr = np.c_[np.cos(th) * d[0] - np.sin(th) * d[1], np.sin(th) * d[0] + np.cos(th) * d[1]] + pivot + t
    free = np.ones(len(order), dtype=bool)
    out: list[tuple[float, np.ndarray]] = []
    while free.any() and len(out) < cfg.candidates:
        i = int(np.argmax(free))  # the lowest cost still free
        out.append((float(th[i]), t[i].copy()))
        dyaw = np.degrees(np.abs((th - th[i] + np.pi) % (2 * np.pi) - np.pi))
        free &= (np.linalg.norm(ctr - ctr[i], axis=1) > cfg.separation_m) | (dyaw > cfg.separation_deg)
    return out


def refine(field: PlanField, pts: np.ndarray, pivot: np.ndarray, theta: float, t: np.ndarray,
           cfg: LocalizeConfig, effective_points: int | None = None) -> Placement:
    """Least squares on the distance with a Cauchy loss (scale = fine truncation / 2) from ``(theta, t)``;
    with ``effective_points`` the covariance of (tx, ty, theta) from the Gauss-Newton Hessian is returned."""
    lever = max(float(np.sqrt(np.mean(np.sum((pts - pts.mean(0)) ** 2, axis=1)))), 1.0)

    def residual(x):  # yaw scaled by the slice's lever arm so the three parameters are comparable
        return field.distance(place(pts, pivot, x[2] / lever, x[:2]))

    x0 = np.array([t[0], t[1], theta * lever])
    res = optimize.least_squares(residual, x0, loss="cauchy", f_scale=cfg.fine_truncate_m / 2,
                                 diff_step=field.cell_m / 4 / np.maximum(np.abs(x0), 1.0), max_nfev=40)
    th, tt = float(res.x[2] / lever), res.x[:2]
    d = field.distance(place(pts, pivot, th, tt))
    score = 1.0 - float(np.mean((np.minimum(d, cfg.fine_truncate_m) / cfg.fine_truncate_m) ** 2))
    cov = None
    if effective_points is not None:
        n = len(pts)
        sigma2 = 2 * res.cost / max(n - 3, 1)
        JtJ = res.jac.T @ res.jac + 1e-9 * np.eye(3)
        cov = sigma2 * np.linalg.inv(JtJ) * (n / min(n, effective_points))
        S = np.diag([1.0, 1.0, 1.0 / lever])
        cov = tuple(map(tuple, S @ cov @ S))
    return Placement(th, (float(tt[0]), float(tt[1])), score, float(np.mean(d < cfg.inlier_m)), cov)


def register_slice(coarse: PlanField, fine: PlanField, pts: np.ndarray, pivot: np.ndarray, theta0: float,
                   cfg: LocalizeConfig) -> tuple[Placement, list[Placement]]:
    """The global fit of slice ``pts`` (N, 2) about ``pivot`` (2,) within ``cfg.search_*`` of ``theta0``.

    Returns (best, the distinct refined answers by score). Raises :class:`PlanFitError` when the best fits
    worse than ``cfg.min_inlier_fraction`` or another answer reaches ``cfg.ambiguity_ratio`` of its score.
    """
    half = np.radians(cfg.search_yaw_deg)
    step = np.radians(cfg.yaw_step_deg)
    yaws = theta0 + np.arange(-half, half + step / 2, step)
    vol, offs = coarse_volume(coarse, pts, pivot, yaws, cfg.search_radius_m)
    centre = pts.mean(0)
    fits = [refine(fine, pts, pivot, th, t, cfg) for th, t in coarse_candidates(vol, yaws, offs, centre, pivot, cfg)]
    fits.sort(key=lambda f: -f.score)
    distinct: list[Placement] = []
    for f in fits:
        if all(_separated((f.theta_rad, np.array(f.t_m)), (o.theta_rad, np.array(o.t_m)), centre, pivot, cfg)
               for o in distinct):
            distinct.append(f)
    best = distinct[0]
    if best.inliers < cfg.min_inlier_fraction:
        raise PlanFitError(f"the wall slice does not fit the floor plan: {100 * best.inliers:.0f} % of its points "
                           f"lie within {cfg.inlier_m} m of a wall (need {100 * cfg.min_inlier_fraction:.0f} %); "
                           "check the plan, its resolution and the initial pose")
    if len(distinct) > 1 and distinct[1].score >= cfg.ambiguity_ratio * best.score:
        raise PlanFitError(f"the floor-plan fit is ambiguous: two answers {_gap(best, distinct[1], centre, pivot)} "
                           f"apart score {best.score:.3f} and {distinct[1].score:.3f} (ratio >= "
                           f"{cfg.ambiguity_ratio}); give a closer initial pose or narrow localize.search_radius_m "
                           "/ search_yaw_deg")
    return best, distinct


def _gap(a: Placement, b: Placement, centre: np.ndarray, pivot: np.ndarray) -> str:
    ca = place(centre[None], pivot, a.theta_rad, np.array(a.t_m))[0]
    cb = place(centre[None], pivot, b.theta_rad, np.array(b.t_m))[0]
    dyaw = np.degrees(abs((a.theta_rad - b.theta_rad + np.pi) % (2 * np.pi) - np.pi))
    return f"{np.linalg.norm(ca - cb):.2f} m / {dyaw:.1f} deg"
