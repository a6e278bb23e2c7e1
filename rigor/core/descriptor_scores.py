"""Panorama-pair similarity of four-view descriptors (paper §3.4, eq. 2), shared by the method's cyclic
retrieval (:mod:`rigor.method.loops.retrieval`) and the evaluation's retrieval AP (:mod:`rigor.eval.retrieval_ap`).

Descriptors ``desc`` (P, 4, D) float32, one L2-normalised row per view. For panoramas t, s,
``M(v, u) = <z_t^v, z_s^u>``; the shift-q diagonal is ``m_q[v] = M(v, (v + q) mod 4)``. Work is done in
panorama blocks, one GEMM per block pair, never forming the (4P, 4P) matrix.
"""
from __future__ import annotations

from typing import Iterator

import numpy as np

from rigor.errors import RigorError
from rigor.geometry.views import N_VIEWS

VIEWS = N_VIEWS
_V = np.arange(VIEWS)
SHIFT_V = _V[None, :]
SHIFT_U = (_V[None, :] + _V[:, None]) % VIEWS  # [q, v] -> u = (v + q) mod 4


def check_desc(desc: np.ndarray) -> np.ndarray:
    desc = np.asarray(desc)
    if desc.ndim != 3 or desc.shape[1] != VIEWS:
        raise RigorError(f"cyclic retrieval needs descriptors of shape (P, 4, D), got {desc.shape}; "
                         "describe all four views of every panorama")
    return np.ascontiguousarray(desc, dtype=np.float32)


def block_similarity(desc: np.ndarray, t0: int, t1: int, s0: int, s1: int) -> np.ndarray:
    """M for panoramas [t0, t1) x [s0, s1) from one GEMM: (bt, 4 v, bs, 4 u) float32 (a view, no copy)."""
    A = desc[t0:t1].reshape(-1, desc.shape[2])
    B = desc[s0:s1].reshape(-1, desc.shape[2])
    return (A @ B.T).reshape(t1 - t0, VIEWS, s1 - s0, VIEWS)


def diagonal_means(M: np.ndarray) -> np.ndarray:
    """Means of the four shift diagonals from strided slices: M (bt, 4, bs, 4) -> (bt, bs, 4 q).
    Any non-finite entry on a diagonal makes its mean non-finite."""
    out = np.empty((M.shape[0], M.shape[2], VIEWS), dtype=np.float32)
    for q in range(VIEWS):
        acc = M[:, 0, :, q].copy()
        for v in range(1, VIEWS):
            acc += M[:, v, :, (v + q) % VIEWS]
        out[..., q] = acc * (1.0 / VIEWS)
    return out


def block_diagonals(desc: np.ndarray, t0: int, t1: int, s0: int, s1: int) -> np.ndarray:
    """Shift diagonals of panoramas [t0, t1) x [s0, s1): (bt, bs, 4 q, 4 v) float32, one GEMM."""
    M = block_similarity(desc, t0, t1, s0, s1).transpose(0, 2, 1, 3)  # [t, s, v, u]
    return M[:, :, SHIFT_V, SHIFT_U]  # [t, s, q, v]


def pano_blocks(start: int, stop: int, size: int) -> Iterator[tuple[int, int]]:
    for a in range(start, stop, size):
        yield a, min(a + size, stop)


def pair_scores(desc: np.ndarray, mode: str, block_rows: int = 1024) -> np.ndarray:
    """(P, P) float64 panorama-pair scores: "cyclic" = max over shifts of the diagonal mean, "single_view" =
    max over the 16 view pairs. Non-finite similarities give NaN. Computed in blocks of ``block_rows`` views."""
    if mode not in ("cyclic", "single_view"):
        raise RigorError(f"pair_scores mode must be 'cyclic' or 'single_view', got {mode!r}")
    desc = check_desc(desc)
    P = desc.shape[0]
    out = np.empty((P, P))
    bp = max(1, block_rows // VIEWS)
    for t0, t1 in pano_blocks(0, P, bp):
        for s0, s1 in pano_blocks(0, P, bp):
            diag = block_diagonals(desc, t0, t1, s0, s1)  # the 16 values of a pair, arranged by shift
            score = diag.mean(axis=-1).max(axis=-1) if mode == "cyclic" else diag.max(axis=(-1, -2))
            score[~np.isfinite(diag).all(axis=(-1, -2))] = np.nan
            out[t0:t1, s0:s1] = score
    return out
