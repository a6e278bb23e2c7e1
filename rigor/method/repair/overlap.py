"""Overlap validation of a rig repair (paper §3.3, last paragraph; the authors' code).

Adjacent views (yaw 90° apart, hfov a little over 90°) see a thin common strip. Samples of that strip are
matched by their *nominal* rig directions ``Q_v normalize(K_v^-1 p)`` (mutual nearest neighbours within a
chord tolerance), which do not depend on any predicted pose, so raw and proposed poses are compared on the
same matches: the normalised 3-D distance of each match ``|X_a - X_b| / mean(depth_a, depth_b)``.
A repair is accepted iff there are enough matches, the median distance drops strictly and the 90th
percentile does not rise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from rigor.config.stages import RepairConfig
from rigor.core.records import JsonRecord
from rigor.geometry.views import N_VIEWS, view_rotations

# Views sorted by yaw (0, 90, 180, 270) and their cyclically adjacent pairs.
ADJACENT_PAIRS = tuple((v, (v + 1) % N_VIEWS) for v in range(N_VIEWS))


@dataclass(frozen=True)
class OverlapCheck(JsonRecord):
    """Matched-ray distances under the raw and the proposed poses (normalised, unitless; NaN -> null)."""

    n_matches: int
    median_raw: float
    median_repaired: float
    p90_raw: float
    p90_repaired: float
    accepted: bool


def _samples(depth: np.ndarray, conf: np.ndarray, K: np.ndarray, Q: np.ndarray, cfg: RepairConfig):
    """Valid grid samples of one view: nominal directions (M, 3), camera rays * depth (M, 3), depth (M,)."""
    s = cfg.overlap_stride_px
    rows, cols = np.mgrid[s // 2:depth.shape[0]:s, s // 2:depth.shape[1]:s]
    d = depth[s // 2::s, s // 2::s].astype(np.float64).ravel()  # = depth[rows, cols], by strided slicing
    c = conf[s // 2::s, s // 2::s].astype(np.float64).ravel()
    fin = np.isfinite(c)
    thr = float(np.quantile(c[fin], cfg.overlap_conf_quantile)) if fin.any() else math.inf
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(d) & (d > 0) & (d < cfg.overlap_max_depth_m) & fin & (c > 0) & (c >= thr)
    pix = np.stack([cols.ravel()[ok], rows.ravel()[ok], np.ones(int(ok.sum()))], axis=1).astype(np.float64)
    rays = pix @ np.linalg.inv(K).T  # z = 1
    dirs = (rays / np.linalg.norm(rays, axis=1, keepdims=True)) @ Q.T
    return dirs, rays * d[ok][:, None], d[ok]


def _mutual_matches(dir_a: np.ndarray, dir_b: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices (ia, ib) of mutual nearest neighbours with chord distance <= tol."""
    if len(dir_a) == 0 or len(dir_b) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    dist_ab, nn_ab = cKDTree(dir_b).query(dir_a, k=1, distance_upper_bound=tol)
    ia = np.nonzero(np.isfinite(dist_ab))[0]
    ib = nn_ab[ia]
    _, nn_ba = cKDTree(dir_a).query(dir_b[ib], k=1)
    keep = nn_ba == ia
    return ia[keep], ib[keep]


def _near_view(dirs: np.ndarray, Q: np.ndarray, K: np.ndarray, shape: tuple[int, int],
               margin_px: float) -> np.ndarray:
    """(M,) bool: panorama-frame directions that project into view (Q, K)'s image grown by margin_px.

    A conservative prefilter: every direction within the match tolerance of one of that view's samples
    passes, so restricting both sides of a pair to it leaves the mutual matches unchanged.
    """
    x = dirs @ Q  # Q^T d for each row: camera-frame direction
    z = x[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * x[:, 0] / z + K[0, 1] * x[:, 1] / z + K[0, 2]
        v = K[1, 1] * x[:, 1] / z + K[1, 2]
    h, w = shape
    return (z > 0) & (u > -margin_px) & (u < w - 1 + margin_px) & (v > -margin_px) & (v < h - 1 + margin_px)


def _pair_matches(sa, sb, Ka, Kb, Qa, Qb, shape, tol, margin_px):
    """Mutual matches of one adjacent pair, as indices into the full sample arrays of a and b."""
    ka = np.nonzero(_near_view(sa[0], Qb, Kb, shape, margin_px))[0]
    kb = np.nonzero(_near_view(sb[0], Qa, Ka, shape, margin_px))[0]
    ia, ib = _mutual_matches(sa[0][ka], sb[0][kb], tol)
    return ka[ia], kb[ib]


def _stats(x: np.ndarray) -> tuple[float, float]:
    if x.size == 0:
        return math.nan, math.nan
    return float(np.median(x)), float(np.quantile(x, 0.9))


def validate_repair(depth: np.ndarray, conf: np.ndarray, K: np.ndarray, T_raw: np.ndarray,
                    T_proposed: np.ndarray, candidate_view: int, cfg: RepairConfig) -> OverlapCheck:
    """Compare adjacent-view agreement under raw and proposed poses of one panorama.

    ``depth``, ``conf`` (4, h, w) of views 0..3; ``K`` (4, 3, 3) predicted intrinsics at (h, w);
    ``T_raw``, ``T_proposed`` (4, 4, 4) camera-to-block poses (normally only ``candidate_view`` differs).
    ``cfg.overlap_pairs == "candidate"`` pools only the two adjacent pairs that involve the candidate;
    ``"all"`` pools all four (reference). Tolerance: ``factor x stride`` pixel-widths of angle, with
    hfov from the median predicted fx, as a chord on the unit sphere.
    """
    Q = view_rotations()
    h, width = depth.shape[1:]
    hfov = 2.0 * math.atan(width / (2.0 * float(np.median(K[:, 0, 0]))))
    ang = hfov / width * cfg.overlap_stride_px * cfg.overlap_tol_factor
    tol = 2.0 * math.sin(ang / 2.0)
    # Pixel growth of an angle `ang` is at most ~fx ang / cos^2 at the image corners (<= 3x at 95° hfov).
    margin_px = 4.0 * float(np.max(K[:, 0, 0])) * ang + 1.0
    pairs = ADJACENT_PAIRS if cfg.overlap_pairs == "all" else tuple(
        p for p in ADJACENT_PAIRS if candidate_view in p)
    samples = {v: _samples(depth[v], conf[v], K[v], Q[v], cfg) for v in sorted({v for p in pairs for v in p})}
    raw, rep = [], []
    for a, b in pairs:
        ia, ib = _pair_matches(samples[a], samples[b], K[a], K[b], Q[a], Q[b], (h, width), tol, margin_px)
        norm = np.maximum((samples[a][2][ia] + samples[b][2][ib]) / 2.0, 1e-6)
        for T, out in ((T_raw, raw), (T_proposed, rep)):
            Xa = samples[a][1][ia] @ T[a, :3, :3].T + T[a, :3, 3]
            Xb = samples[b][1][ib] @ T[b, :3, :3].T + T[b, :3, 3]
            out.append(np.linalg.norm(Xa - Xb, axis=1) / norm)
    raw_d = np.concatenate(raw) if raw else np.zeros(0)
    rep_d = np.concatenate(rep) if rep else np.zeros(0)
    med_raw, p90_raw = _stats(raw_d)
    med_rep, p90_rep = _stats(rep_d)
    accepted = bool(raw_d.size >= cfg.overlap_min_matches and med_rep < med_raw and p90_rep <= p90_raw)
    return OverlapCheck(int(raw_d.size), med_raw, med_rep, p90_raw, p90_rep, accepted)
