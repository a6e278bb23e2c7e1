"""Legacy single-view loop retrieval (DA3-Legacy, the reference's baseline): nearest neighbours of single
images, the reference's image NMS. The method's own search is the cyclic one (rigor.method.loops.retrieval)."""
from __future__ import annotations

import logging

import numpy as np

from rigor.config.stages import RetrievalConfig
from rigor.core.descriptor_scores import VIEWS, pano_blocks
from rigor.errors import RigorError
from rigor.method.loops.candidates import LoopCandidate

log = logging.getLogger(__name__)


def _topk_neighbours(desc: np.ndarray, k: int, rows: int) -> tuple[np.ndarray, np.ndarray]:
    """The k best inner-product neighbours of every row, self excluded: (N, k) indices and similarities."""
    N = desc.shape[0]
    k = min(k, N - 1)
    idx = np.empty((N, k), dtype=np.int64)
    sim = np.empty((N, k), dtype=np.float32)
    for r0, r1 in pano_blocks(0, N, rows):
        S = desc[r0:r1] @ desc.T
        S[~np.isfinite(S)] = -np.inf
        S[np.arange(r1 - r0), np.arange(r0, r1)] = -np.inf  # never the image itself
        part = np.argpartition(-S, k - 1, axis=1)[:, :k]
        idx[r0:r1] = part
        sim[r0:r1] = np.take_along_axis(S, part, axis=1)
    return idx, sim


def single_view_candidates(desc: np.ndarray, cfg: RetrievalConfig) -> list[LoopCandidate]:
    """Legacy single-view retrieval (DA3-Legacy): ``desc`` (N, D) float32 over global view ids (N = 4P).

    For every image, its ``legacy_top_k`` nearest neighbours by inner product (self excluded) are accepted
    if ``sim > legacy_threshold`` and ``|i - j| > legacy_min_gap_images``; pairs are deduplicated, sorted
    by similarity and thinned by the reference's image NMS (radius ``legacy_nms_images``).
    """
    desc = np.ascontiguousarray(desc, dtype=np.float32)
    if desc.ndim != 2 or desc.shape[0] < 2:
        raise RigorError(f"single-view retrieval needs descriptors (N >= 2, D), got {desc.shape}")
    N = desc.shape[0]
    idx, sim = _topk_neighbours(desc, cfg.legacy_top_k, cfg.block_rows)
    best: dict[tuple[int, int], float] = {}
    far = np.abs(idx - np.arange(N)[:, None]) > cfg.legacy_min_gap_images
    ii, kk = np.nonzero((sim > cfg.legacy_threshold) & far)
    for i, k in zip(ii, kk):
        pair = (min(int(i), int(idx[i, k])), max(int(i), int(idx[i, k])))
        best[pair] = max(best.get(pair, -np.inf), float(sim[i, k]))
    order = sorted(best.items(), key=lambda kv: (-kv[1], kv[0]))
    kept = _image_nms([p for p, _ in order], cfg.legacy_nms_images, N)
    cands = [_single_view_candidate(desc, i, j, best[(i, j)]) for i, j in kept]
    log.info("single-view retrieval: %d images, %d pairs, %d after NMS", N, len(order), len(cands))
    return cands


def _image_nms(pairs: list[tuple[int, int]], r: int, n: int) -> list[tuple[int, int]]:
    """The reference's image NMS: keep a pair unless an endpoint is suppressed, then suppress
    ``[i1 - r, min(i1 + r + 1, i2))`` and ``[max(i1 + 1, i2 - r), min(i2 + r + 1, n))``."""
    suppressed = np.zeros(n, dtype=bool)
    kept = []
    for i1, i2 in pairs:
        if suppressed[i1] or suppressed[i2]:
            continue
        kept.append((i1, i2))
        suppressed[max(0, i1 - r):min(i1 + r + 1, i2)] = True
        suppressed[max(i1 + 1, i2 - r):min(i2 + r + 1, n)] = True
    return kept


def _single_view_candidate(desc: np.ndarray, i: int, j: int, sim: float) -> LoopCandidate:
    ta, va = divmod(i, VIEWS)
    tb, vb = divmod(j, VIEWS)
    q = (vb - va) % VIEWS
    vals = (float(sim),) * VIEWS
    if (tb + 1) * VIEWS <= desc.shape[0]:  # diagnostics: the whole diagonal through (va, vb)
        A = desc[ta * VIEWS:(ta + 1) * VIEWS]
        B = desc[tb * VIEWS:(tb + 1) * VIEWS]
        vals = tuple(float(A[v] @ B[(v + q) % VIEWS]) for v in range(VIEWS))
    return LoopCandidate(ta, tb, va, vb, q, float(sim), vals, "single_view")
