"""Loop retrieval: capture-cyclic four-view scoring (paper §3.4, eq. 2), its NMS and the verification budget; the
legacy single-view search is in rigor.method.loops.single_view.

Descriptors: ``desc`` (P, 4, D) float32, one L2-normalised row per view, view v of panorama t at global view id
``g = 4 t + v``. For panoramas t < s, ``M(v, u) = <z_t^v, z_s^u>`` and the shift-q diagonal is
``m_q[v] = M(v, (v + q) mod 4)``; q* maximises (mean, median) of the diagonal.

Memory: the cyclic search never forms the (4P, 4P) similarity matrix. It walks panorama blocks of
``cfg.block_rows`` views, one GEMM per block pair, so memory is O(P·4·D + block_rows²) plus the pairs that
pass, kept as arrays of 14 bytes a pair until the NMS. Their number grows with the square of the walk's length
where a walk covers its floor again and again (5,353 panoramas over one floor: tens of millions, 0.39 GB above
the descriptors), so beyond ``cfg.max_pairs_in_memory`` the search runs again once per score band and the NMS
takes the bands best first (:func:`cyclic_candidates`): the same candidates in bounded memory.
"""
from __future__ import annotations

import logging

import numpy as np

from rigor.config.stages import RetrievalConfig
from rigor.core.descriptor_scores import (SHIFT_U, SHIFT_V, VIEWS, block_similarity, check_desc,
                                          diagonal_means, pano_blocks)
from rigor.method.loops.candidates import LoopCandidate
from rigor.method.loops.single_view import single_view_candidates

log = logging.getLogger(__name__)

# Stage declaration (rigor/pipeline/stage_keys.py): bump VERSION when the output changes; the unit key
# covers every config section listed here.
VERSION = "2"  # 2: the verification budget (max_per_window per window_panoramas)
CONFIG_SECTIONS = ("retrieval",)
NMS_CHUNK = 1 << 16  # pairs converted to Python ints at once by the NMS
SCORE_BINS = 1 << 16  # score bins of the banded search (cyclic_candidates): bands are whole bins
SCREEN_SLACK = 1e-4  # >> the float32 rounding between two summation orders of a 4-value mean (~1e-6)


def _best_shift(diag: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q* by the largest (mean, median) tuple. diag (..., 4 q, 4 v) -> (q*, mean, values) of the best row."""
    mean = diag.mean(axis=-1)
    srt = np.sort(diag, axis=-1)
    median = 0.5 * (srt[..., 1] + srt[..., 2])
    tied = mean == mean.max(axis=-1, keepdims=True)
    q = np.argmax(np.where(tied, median, -np.inf), axis=-1)
    vals = np.take_along_axis(diag, q[..., None, None], axis=-2)[..., 0, :]
    return q, np.take_along_axis(mean, q[..., None], axis=-1)[..., 0], vals


def cyclic_candidates(desc: np.ndarray, cfg: RetrievalConfig) -> list[LoopCandidate]:
    """Capture-cyclic loop candidates (paper eq. 2), after capture-level NMS, best first.

    ``desc`` (P, 4, D) float32, rows L2-normalised. Pairs t < s with ``s - t > cfg.min_gap_panoramas`` are
    kept if the best diagonal's mean exceeds ``mean_threshold`` and at least ``min_support_views`` of its
    values reach ``min_view_score``. A pair with any non-finite similarity is skipped (fail closed).

    Memory: the passing pairs are held for the NMS, which visits them best first. When more than
    ``cfg.max_pairs_in_memory`` pass, the search runs again once per score band (whole bins of
    :func:`_score_bin`, from the best down, each within the bound where a bin allows), and the NMS goes on
    from band to band: the same order, so the same candidates, in bounded memory.
    """
    desc = check_desc(desc)
    P = desc.shape[0]
    bp = max(1, cfg.block_rows // VIEWS)
    blocks = [(t0, t1, s0, s1) for t0, t1 in pano_blocks(0, P, bp)
              for s0, s1 in pano_blocks(t0 + cfg.min_gap_panoramas + 1, P, bp)]
    hist = np.zeros(SCORE_BINS, dtype=np.int64)
    spans: list[tuple[int, int] | None] = []  # per block pair: its lowest and highest bin, None without pairs
    held: list[tuple[np.ndarray, ...]] | None = []  # the passing pairs while within the bound
    n_held = 0
    for block in blocks:
        cols = _passing(desc, block, cfg)
        bins = _score_bin(cols[-1], cfg.mean_threshold)
        spans.append((int(bins.min()), int(bins.max())) if len(bins) else None)
        hist += np.bincount(bins, minlength=SCORE_BINS)
        if held is not None:
            held.append(cols)
            n_held += len(bins)
            if n_held > cfg.max_pairs_in_memory:
                held = None  # too many: the bands below
    total = int(hist.sum())
    if not total:
        log.info("cyclic retrieval: %d panoramas, 0 candidates", P)
        return []
    nms = PairSuppressor(cfg.nms_panoramas)
    if held is not None:
        kept = [_nms_band(nms, held)]
        bands = 1
    else:
        kept = []
        ranges = _bands(hist, cfg.max_pairs_in_memory)
        for lo, hi in ranges:
            screen = _band_scores(lo, hi, cfg.mean_threshold)
            band = [_in_band(_passing(desc, block, cfg, screen), lo, hi, cfg.mean_threshold)
                    for block, span in zip(blocks, spans) if span is not None and span[0] < hi and span[1] >= lo]
            kept.append(_nms_band(nms, band))
        bands = len(ranges)
    del held
    t, s, q, va, vb, mean = (np.concatenate(cols) for cols in zip(*kept))
    vals = _diagonals_again(desc, t, s, q, bp, cfg.min_gap_panoramas)
    out = [LoopCandidate(int(t[k]), int(s[k]), int(va[k]), int(vb[k]), int(q[k]), float(mean[k]),
                         tuple(float(x) for x in vals[k]), "cyclic") for k in range(len(t))]
    log.info("cyclic retrieval: %d panoramas, %d candidates, %d after NMS%s", P, total, len(out),
             f" (in {bands} score bands)" if bands > 1 else "")
    return out


def _passing(desc: np.ndarray, block: tuple[int, int, int, int], cfg: RetrievalConfig,
             screen: tuple[float, float] | None = None) -> tuple[np.ndarray, ...]:
    """The pairs of panorama blocks [t0, t1) x [s0, s1) that pass the cyclic test: (t, s, q, va, mean), 14
    bytes a pair (a floor walked 8 times in 5,353 panoramas: millions); ``va`` is the best entry of the
    selected diagonal (its values are taken again for the kept pairs only, from the same block GEMM).
    ``screen`` (lo, hi): only pairs whose best diagonal mean lies in [lo, hi] go on to the exact test (a
    score band's pass; :func:`_band_scores` widens the band so that no pair of it is lost)."""
    t0, t1, s0, s1 = block
    M = block_similarity(desc, t0, t1, s0, s1)
    # Cheap screen on the best diagonal mean (NaN fails it), then the exact test on survivors only.
    best = diagonal_means(M).max(axis=-1)
    gap = np.arange(s0, s1)[None, :] - np.arange(t0, t1)[:, None]
    test = (best > cfg.mean_threshold) & (gap > cfg.min_gap_panoramas)
    if screen is not None:
        test &= (best >= screen[0]) & (best <= screen[1])
    ii, jj = np.nonzero(test)
    Ms = M[ii, :, jj, :]  # (n, 4 v, 4 u) survivors only
    q, mean, vals = _best_shift(Ms[:, SHIFT_V, SHIFT_U])
    ok = (np.isfinite(Ms).all(axis=(1, 2)) & (mean > cfg.mean_threshold)
          & ((vals >= cfg.min_view_score).sum(axis=-1) >= cfg.min_support_views))
    return ((t0 + ii[ok]).astype(np.int32), (s0 + jj[ok]).astype(np.int32), q[ok].astype(np.int8),
            np.argmax(vals[ok], axis=1).astype(np.int8), mean[ok])


def _score_bin(mean: np.ndarray, threshold: float) -> np.ndarray:
    """The score band bin of passing means (> ``threshold``): int64 in [0, SCORE_BINS), non-decreasing in the
    mean, so equal means share a bin and a higher bin holds only higher means."""
    width = max(1.0 - threshold, 1e-3)
    b = ((mean.astype(np.float64) - threshold) * (SCORE_BINS / width)).astype(np.int64)
    return np.clip(b, 0, SCORE_BINS - 1)


def _band_scores(lo: int, hi: int, threshold: float) -> tuple[float, float]:
    """Scores [lo, hi] holding every mean of bins [lo, hi) (:func:`_score_bin`), widened by
    :data:`SCREEN_SLACK`: the screen's best diagonal mean (summed in another order) and the exact mean differ
    by float32 rounding only. Open-ended at the first and the last bin."""
    width = max(1.0 - threshold, 1e-3)
    return (-np.inf if lo == 0 else threshold + lo * width / SCORE_BINS - SCREEN_SLACK,
            np.inf if hi == SCORE_BINS else threshold + hi * width / SCORE_BINS + SCREEN_SLACK)


def _bands(hist: np.ndarray, cap: int) -> list[tuple[int, int]]:
    """Bin ranges [lo, hi), from the highest bins down, each holding at most ``cap`` pairs unless one bin
    alone holds more; together they cover every bin."""
    out, hi, n = [], len(hist), 0
    for b in np.flatnonzero(hist)[::-1].tolist():
        if n and n + hist[b] > cap:
            out.append((b + 1, hi))
            hi, n = b + 1, 0
        n += int(hist[b])
    out.append((0, hi))
    return out


def _in_band(cols: tuple[np.ndarray, ...], lo: int, hi: int, threshold: float) -> tuple[np.ndarray, ...]:
    bins = _score_bin(cols[-1], threshold)
    sel = (bins >= lo) & (bins < hi)
    return tuple(c[sel] for c in cols)


def _nms_band(nms: PairSuppressor, cols: list[tuple[np.ndarray, ...]]) -> tuple[np.ndarray, ...]:
    """The pairs of one band kept by ``nms`` (which remembers the bands before), in visiting order:
    (t, s, q, va, vb, mean)."""
    t, s, q, va, mean = (np.concatenate(c) for c in zip(*cols))
    vb = ((va + q) % VIEWS).astype(np.int8)
    order = np.lexsort((vb, va, s, t, -mean))  # _score_order's, on arrays (float32 negation is exact)
    keep = np.asarray(nms.keep(t, s, order), dtype=np.int64)
    return t[keep], s[keep], q[keep], va[keep], vb[keep], mean[keep]


def _diagonals_again(desc: np.ndarray, t: np.ndarray, s: np.ndarray, q: np.ndarray, bp: int,
                     gap: int) -> np.ndarray:
    """(n, 4) the selected diagonals of pairs (t, s) at shifts q, each from the block GEMM that scored it in
    :func:`cyclic_candidates` (t's block starts at a multiple of ``bp``, s's blocks at ``t0 + gap + 1``)."""
    P = desc.shape[0]
    t0 = (t // bp) * bp
    first = t0 + gap + 1
    s0 = first + ((s - first) // bp) * bp
    out = np.empty((len(t), VIEWS), dtype=np.float32)
    v = np.arange(VIEWS)
    for a, b in sorted(set(zip(t0.tolist(), s0.tolist()))):
        sel = np.nonzero((t0 == a) & (s0 == b))[0]
        M = block_similarity(desc, a, min(a + bp, P), b, min(b + bp, P))
        u = (v[None, :] + q[sel, None]) % VIEWS
        out[sel] = M[(t[sel] - a)[:, None], v[None, :], (s[sel] - b)[:, None], u]
    return out


class PairSuppressor:
    """Greedy capture-level NMS over pairs (a, b), fed in visiting order, possibly in several calls: a pair is
    kept unless a kept pair lies within ``radius`` in both indices. Kept pairs sit in a grid of
    (radius + 1)-wide cells, so each test looks at 3 x 3 cells: O(n) after the sort (a 5,000-panorama walk has
    millions of raw pairs), the same result as testing every kept pair."""

    def __init__(self, radius: int) -> None:
        self.radius = radius
        self.cell = radius + 1
        self.grid: dict[tuple[int, int], list[tuple[int, int]]] = {}

    def keep(self, a: np.ndarray, b: np.ndarray, order: np.ndarray) -> list[int]:
        """The indices of ``order`` kept, in visiting order (the pairs kept by earlier calls suppress too)."""
        radius, cell, grid = self.radius, self.cell, self.grid
        kept: list[int] = []
        order = np.asarray(order)
        for c0 in range(0, len(order), NMS_CHUNK):  # Python ints a chunk at a time, never a list of every pair
            idx = order[c0:c0 + NMS_CHUNK]
            for i, ai, bi in zip(idx.tolist(), a[idx].tolist(), b[idx].tolist()):
                ca, cb = ai // cell, bi // cell
                if any(abs(ka - ai) <= radius and abs(kb - bi) <= radius
                       for da in (-1, 0, 1) for db in (-1, 0, 1) for ka, kb in grid.get((ca + da, cb + db), ())):
                    continue
                kept.append(i)
                grid.setdefault((ca, cb), []).append((ai, bi))
        return kept


def nms_order(a: np.ndarray, b: np.ndarray, order: np.ndarray, radius: int) -> list[int]:
    """Greedy capture-level NMS (:class:`PairSuppressor`) over pairs (a[i], b[i]) visited in ``order``; the
    kept indices in visiting order."""
    return PairSuppressor(radius).keep(a, b, order)


def _score_order(cands: list[LoopCandidate]) -> list[LoopCandidate]:
    return sorted(cands, key=lambda c: (-c.score, c.pano_a, c.pano_b, c.view_a, c.view_b))


def capture_nms(cands: list[LoopCandidate], radius: int) -> list[LoopCandidate]:
    """Capture-level NMS: in score order, drop a pair if both ``|a - k_a| <= radius`` and
    ``|b - k_b| <= radius`` for an already kept pair (k_a, k_b)."""
    ordered = _score_order(cands)
    a = np.array([c.pano_a for c in ordered], dtype=np.int64)
    b = np.array([c.pano_b for c in ordered], dtype=np.int64)
    return [ordered[i] for i in nms_order(a, b, np.arange(len(ordered)), radius)]


def budget(cands: list[LoopCandidate], per_window: int | None, window: int) -> list[LoopCandidate]:
    """The verification budget: walking ``cands`` in their order (best first), keep a candidate while fewer
    than ``per_window`` kept ones have their later panorama in its window ``pano_b // window``; all of them
    for ``per_window`` None. A walk covering its floor 8 times makes a candidate for nearly every pair of
    passes of a place; the budget bounds the joint predictions by ``per_window * P / window``."""
    if per_window is None:
        return list(cands)
    used: dict[int, int] = {}
    kept = []
    for c in cands:
        w = c.pano_b // window
        if used.get(w, 0) < per_window:
            used[w] = used.get(w, 0) + 1
            kept.append(c)
    if len(kept) < len(cands):
        log.info("verification budget (%d per %d panoramas): %d -> %d candidates", per_window, window,
                 len(cands), len(kept))
    return kept


def retrieve(desc: np.ndarray, cfg: RetrievalConfig) -> list[LoopCandidate]:
    """Dispatch on ``cfg.mode``: (P, 4, D) descriptors -> candidates best first (none for mode "none"), within
    the verification budget (:func:`budget`)."""
    if cfg.mode == "none":
        return []
    if cfg.mode == "single_view":
        d = np.asarray(desc)
        cands = single_view_candidates(d.reshape(-1, d.shape[-1]), cfg)
    else:
        cands = cyclic_candidates(desc, cfg)
    return budget(cands, cfg.max_per_window, cfg.window_panoramas)
