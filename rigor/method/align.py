"""Sequential block alignment: a robust Sim(3) between adjacent blocks from their shared views.

Paper §3.3 ("confidence-weighted pointmap alignment"); the authors' code. Adjacent blocks predict the same
shared views, so pixel (i, j) of a shared view is an exact correspondence: its point in the next block's
frame (source) and in the previous block's frame (target). A weighted similarity fit (scale from the ratio
of weighted RMS spreads, rotation by Kabsch) is refined by Huber IRLS (both in rigor/method/sim3_fit.py).
``S_prev_next`` maps the next block's frame into the previous block's frame.

Bad input never raises here: too few valid pixels or non-finite values fall back to aligning the shared
views' camera poses (``method="poses"``), and if that is degenerate too, to the identity
(``method="identity"``); both are reported with ``ok=False`` and a reason, so the pipeline can bridge
the edge and say so.
"""
from __future__ import annotations

import functools
import logging
import math

import numpy as np

from rigor.config.stages import AlignConfig
from rigor.core.numerics import unravel_3d
from rigor.core.prediction import BlockPrediction
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import proj_so3
from rigor.method.blocks import Block, shared_views
from rigor.method.sim3_fit import AlignmentError, AlignResult, checked_sim3, irls_sim3

log = logging.getLogger(__name__)

# Stage declaration (rigor/pipeline/stage_keys.py): bump VERSION when the output changes; the unit key
# covers every config section listed here.
VERSION = "3"  # 3: evenly spaced sample examined first (EXAMINE_FACTOR)
CONFIG_SECTIONS = ("align",)

# Pixels examined per returned correspondence (with align.max_points > 0): the evenly spaced sample of
# whole rows is taken before the validity test, so the test, the medians and the selection see ~131 k
# pixels, not the shared views' 2.7 M (at 504x336); 2x leaves max_points used pixels unless over half of
# the examined ones are invalid.
EXAMINE_FACTOR = 2
MIN_POSE_SPREAD = 1e-9  # camera centres closer than this (block units) carry no scale information


def block_correspondences(pred_prev: BlockPrediction, prev: Block, pred_next: BlockPrediction,
                          nxt: Block, cfg: AlignConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel correspondences of the shared views (the authors' code, subsampled first).

    Returns ``src`` (M, 3) float64 points in the next block's frame, ``dst`` (M, 3) the same pixels in the
    previous block's frame, ``w`` (M,) = sqrt(conf_prev conf_next). With ``cfg.max_points > 0`` only
    evenly spaced whole image rows of the shared views (view-major order), ``EXAMINE_FACTOR x
    cfg.max_points`` pixels rounded up to whole rows (all rows when there are fewer), are examined; rows,
    not scattered pixels, so the sample reads ~1/20 of the maps' memory. A sampled pixel is used iff both
    confidences exceed ``cfg.conf_ratio x min(median conf_prev, median conf_next)`` (medians over the
    sample's finite confidences), both depths are finite and positive and both points finite; of the used
    ones an evenly spaced subset of at most ``cfg.max_points`` is returned, in pixel order. Each side is
    back-projected with its own K and T_block_cam. Raises :class:`AlignmentError` when the blocks share no
    view or their shared maps differ in size.
    """
    shared = shared_views(prev, nxt)
    if len(shared) == 0:
        raise AlignmentError(f"blocks {prev.index} and {nxt.index} share no view")
    ip = slice(shared.start - prev.start, shared.stop - prev.start)  # views, not copies
    jn = slice(shared.start - nxt.start, shared.stop - nxt.start)
    if ip.stop > pred_prev.n_views or jn.stop > pred_next.n_views:
        raise AlignmentError("a prediction has fewer views than its block")
    c1, c2 = pred_prev.conf[ip], pred_next.conf[jn]
    d1, d2 = pred_prev.depth[ip], pred_next.depth[jn]
    if c1.shape != c2.shape or d1.shape != c1.shape or d2.shape != c2.shape:
        raise AlignmentError(f"shared views differ in size: {d1.shape} vs {d2.shape}")
    n_rows, width = c1.shape[0] * c1.shape[1], c1.shape[2]
    n_examine = -(-EXAMINE_FACTOR * cfg.max_points // width)  # rows, rounded up
    if 0 < n_examine < n_rows:  # evenly spaced whole rows: ~20x fewer pixels (and memory) than the views
        rows = _even_index(n_rows, n_examine)
        c1s, c2s, d1s, d2s = (a.reshape(n_rows, width)[rows].reshape(-1) for a in (c1, c2, d1, d2))
        pix = _row_pixels(n_rows, width, n_examine)
    else:
        pix = None
        c1s, c2s, d1s, d2s = (a.reshape(-1) for a in (c1, c2, d1, d2))
    thr = cfg.conf_ratio * min(_median_conf(c1s), _median_conf(c2s))
    with np.errstate(invalid="ignore"):
        mask = (c1s > thr) & (c2s > thr) & (d1s > 0) & (d2s > 0) & (d1s < np.inf) & (d2s < np.inf)
    used = np.flatnonzero(mask)
    if 0 < cfg.max_points < len(used):
        used = used[_even_index(len(used), cfg.max_points)]
    flat = used if pix is None else pix[used]
    v, r, c = unravel_3d(flat, c1.shape)
    src = _backproject_pixels(d2s[used], v, r, c, pred_next.K[jn], pred_next.T_block_cam[jn])
    dst = _backproject_pixels(d1s[used], v, r, c, pred_prev.K[ip], pred_prev.T_block_cam[ip])
    w = np.sqrt(c1s[used].astype(np.float64) * c2s[used].astype(np.float64))
    good = np.isfinite(src).all(axis=0) & np.isfinite(dst).all(axis=0) & np.isfinite(w)
    if not good.all():
        src, dst, w = src[:, good], dst[:, good], w[good]
    return np.ascontiguousarray(src.T), np.ascontiguousarray(dst.T), w  # (M, 3) rows, as documented


@functools.lru_cache(maxsize=16)
def _even_index(size: int, n: int) -> np.ndarray:
    """``(arange(n) * size) // n``: n evenly spaced indices of ``size`` values (cached, read-only)."""
    idx = (np.arange(n, dtype=np.int64) * size) // n
    idx.setflags(write=False)
    return idx


@functools.lru_cache(maxsize=16)
def _row_pixels(n_rows: int, width: int, n: int) -> np.ndarray:
    """Flat pixel indices (n * width,) of the rows ``_even_index(n_rows, n)`` of (n_rows, width) maps."""
    pix = (_even_index(n_rows, n)[:, None] * width + np.arange(width)).reshape(-1)
    pix.setflags(write=False)
    return pix


def _median_conf(conf: np.ndarray) -> float:
    """Median of the finite values of the sampled confidences ``conf`` (1-D)."""
    finite = np.isfinite(conf)
    flat = conf if finite.all() else conf[finite]
    if flat.size == 0:
        raise AlignmentError("shared views have no finite confidence")
    return float(np.median(flat))


def _backproject_pixels(d: np.ndarray, v: np.ndarray, r: np.ndarray, c: np.ndarray, K: np.ndarray,
                        T: np.ndarray) -> np.ndarray:
    """Block-frame points as (3, M) coordinate rows, of pixels (row r, column c) of views v (sorted) with
    z-depths d.

    Same formula as rigor.geometry.camera.backproject_depth (``X = R K^-1 [u, v, 1] d + c``), evaluated
    only at the used pixels, with per-view K (V, 3, 3) and camera-to-block T (V, 4, 4). The products equal
    the (M, 3) ``(pix d) @ (R K^-1)^T`` formulation bit for bit.
    """
    d = d.astype(np.float64)
    pd = np.stack([c * d, r * d, d])  # (3, M): [u, v, 1] d
    out = np.empty((3, len(d)))
    bounds = np.searchsorted(v, np.arange(len(K) + 1))
    for k in range(len(K)):
        sl = slice(bounds[k], bounds[k + 1])
        if sl.start == sl.stop:
            continue
        A = T[k, :3, :3] @ np.linalg.inv(K[k])  # R K^-1, one 3x3 per view
        out[:, sl] = A @ pd[:, sl] + T[k, :3, 3][:, None]
    return out


def pose_sim3(T_dst: np.ndarray, T_src: np.ndarray) -> Sim3:
    """Similarity mapping the ``T_src`` poses' frame into the ``T_dst`` poses' frame from V shared views.

    ``T_dst``, ``T_src``: (V, 4, 4) camera-to-block poses of the same views. Rotation = chordal mean of
    ``R_dst R_src^T``; scale = ratio of the RMS spreads of the camera centres (1 when the centres do not
    spread, e.g. a single panorama); translation from the centroids. Needs no non-collinear centres,
    unlike a centre-only Umeyama (a straight walk). Raises :class:`AlignmentError` when non-finite.
    """
    T_dst = np.asarray(T_dst, dtype=np.float64)
    T_src = np.asarray(T_src, dtype=np.float64)
    if not (np.all(np.isfinite(T_dst)) and np.all(np.isfinite(T_src))) or len(T_dst) == 0:
        raise AlignmentError("shared-view poses are empty or not finite")
    R_d, R_s = proj_so3(T_dst[:, :3, :3]), proj_so3(T_src[:, :3, :3])
    R = proj_so3(np.sum(R_d @ np.swapaxes(R_s, -1, -2), axis=0))
    c_d, c_s = T_dst[:, :3, 3], T_src[:, :3, 3]
    mu_d, mu_s = c_d.mean(axis=0), c_s.mean(axis=0)
    sd = math.sqrt(float(np.mean(np.sum((c_d - mu_d) ** 2, axis=1))))
    ss = math.sqrt(float(np.mean(np.sum((c_s - mu_s) ** 2, axis=1))))
    s = sd / ss if sd > MIN_POSE_SPREAD and ss > MIN_POSE_SPREAD else 1.0
    return checked_sim3(Sim3(s, R, mu_d - s * R @ mu_s))


def align_blocks(pred_prev: BlockPrediction, prev: Block, pred_next: BlockPrediction, nxt: Block,
                 cfg: AlignConfig) -> AlignResult:
    """``S_prev_next`` (next block frame -> previous block frame) from the shared views; never raises on
    bad predictions (see module docstring). ``ok`` is True only for a point-based fit."""
    try:
        src, dst, w = block_correspondences(pred_prev, prev, pred_next, nxt, cfg)
        if len(src) < cfg.min_points:
            raise AlignmentError(f"only {len(src)} valid shared pixels (< {cfg.min_points})")
        return irls_sim3(src, dst, w, cfg)
    except (AlignmentError, np.linalg.LinAlgError, ValueError) as e:
        why = f"point alignment failed: {e}"
    log.warning("blocks %d-%d: %s; falling back to shared-view poses", prev.index, nxt.index, why)
    shared = shared_views(prev, nxt)
    ip = np.arange(shared.start, shared.stop) - prev.start
    jn = np.arange(shared.start, shared.stop) - nxt.start
    try:
        S = pose_sim3(pred_prev.T_block_cam[ip], pred_next.T_block_cam[jn])
        c_err = np.linalg.norm(pred_prev.T_block_cam[ip, :3, 3] - S.apply(pred_next.T_block_cam[jn, :3, 3]),
                               axis=1)
        return AlignResult(S, float(c_err.mean()), len(ip), 0, "poses", False, why + "; aligned camera poses")
    except (AlignmentError, np.linalg.LinAlgError, ValueError, IndexError) as e:
        why = f"{why}; pose alignment failed: {e}"
    log.warning("blocks %d-%d: %s; using the identity", prev.index, nxt.index, why)
    return AlignResult(Sim3.identity(), float("nan"), 0, 0, "identity", False, why + "; identity used")
