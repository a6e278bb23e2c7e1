"""Small exact numerics shared across layers: rank selection in boolean masks, 3-D unravelling, and the one
rule for non-finite floats in JSON records (``finite_or_none``)."""
from __future__ import annotations

import math

import numpy as np

_BYTE_SELECT = np.zeros((256, 8), dtype=np.int64)  # [b, j]: position of the j-th set bit of byte b (LSB first)
for _b in range(256):
    _bits = [i for i in range(8) if _b >> i & 1]
    _BYTE_SELECT[_b, :len(_bits)] = _bits
del _b, _bits


def nth_true(mask: np.ndarray, ranks: np.ndarray) -> np.ndarray:
    """``np.flatnonzero(mask)[ranks]`` without materialising every True index.

    ``mask`` bool, any shape (C order); ``ranks`` (P,) int, each in ``[0, count_nonzero(mask))`` (sorted
    ranks are fastest). Returns (P,) int64 flat indices. The mask is bit-packed (8 pixels a byte), the
    byte holding each rank found on the cumulative popcounts, the bit in it from a table: exact integer
    work, about 3x faster than ``flatnonzero`` on dense masks of millions of pixels.
    """
    packed = np.packbits(np.ascontiguousarray(mask).reshape(-1), bitorder="little")
    counts = np.bitwise_count(packed)
    cum = np.cumsum(counts, dtype=np.int64)
    ranks = np.asarray(ranks, dtype=np.int64)
    byte = np.searchsorted(cum, ranks, side="right")
    within = ranks - cum[byte] + counts[byte]
    return byte * 8 + _BYTE_SELECT[packed[byte], within]


def unravel_3d(flat: np.ndarray, shape: tuple[int, int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``np.unravel_index(flat, shape)`` for a 3-D C-order shape and non-negative int64 ``flat`` (the same
    integers, by division with remainder; ~3x faster)."""
    plane = shape[1] * shape[2]
    a = flat // plane
    rest = flat - a * plane
    b = rest // shape[2]
    return a, b, rest - b * shape[2]


def finite_or_none(x) -> float | None:
    """``float(x)``, or None when ``x`` is None or not finite (strict JSON has no NaN or inf)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None
