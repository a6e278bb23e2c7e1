"""The weight-free ``classical`` descriptor: gradient-orientation grid + coarse colour layout.

| call | input | output |
|---|---|---|
| ``ClassicalDescriptor(cfg).describe(images)`` | (N, H, W, 3) uint8 RGB, any H, W | (N, D) float32, rows L2-normalised |

D = grid² · orientation_bins + (grid/2)² · orientation_bins + grid² · 3 · colour_bins.
Recipe per image: square resize to ``image_size_px`` (INTER_AREA, the aspect is squashed like SALAD's
input), luminance gradients (Sobel), magnitude-weighted unsigned orientation histograms with linear
soft-binning on a ``grid x grid`` and a half-resolution grid, per-cell histograms of chromaticity (r, g)
and brightness on the ``grid x grid``, then per part: power (square-root, Hellinger) normalisation, centring against the
fixed expected direction of an uninformative histogram (so unrelated images score near 0 instead of
~0.8: every raw histogram is positive), L2, weighting, concatenation, L2. Pure numpy/OpenCV, deterministic.

Calibration: :data:`CENTRE` (how much of the common direction is removed) and the part weights were chosen
on the loop world so that the same place seen in the same direction scores far above the retrieval
thresholds (mean > 0.65, every view >= 0.50) and other places mostly below (docs/simulator.md gives the
measured values); no further monotone calibration was needed.
"""
from __future__ import annotations

import functools

import cv2
import numpy as np

from rigor.config.backends import ClassicalDescriptorConfig
from rigor.errors import BackendError

VERSION = 1
CENTRE = 1.0  # fraction of the uniform direction removed from each part (calibration, see docstring)
COLOUR_WEIGHT = 1.2  # weight of the colour part relative to the gradient parts
COARSE_WEIGHT = 0.8  # weight of the coarse gradient grid relative to the fine one
BATCH = 64  # images per vectorised batch (bounds the transient memory, ~20 MB at 128 px)


class ClassicalDescriptor:
    """:class:`~rigor.backends.protocols.Descriptor` computed from pixels (see module docstring)."""

    def __init__(self, cfg: ClassicalDescriptorConfig):
        self.cfg = cfg

    @property
    def identity(self) -> dict:
        return {"kind": "classical", "version": VERSION, "config": self.cfg.model_dump(mode="json"),
                "centre": CENTRE, "colour_weight": COLOUR_WEIGHT, "coarse_weight": COARSE_WEIGHT}

    @property
    def dim(self) -> int:
        g, b, c = self.cfg.grid, self.cfg.orientation_bins, self.cfg.colour_bins
        return g * g * b + _coarse(g) ** 2 * b + g * g * 3 * c

    def describe(self, images: np.ndarray) -> np.ndarray:
        """(N, H, W, 3) uint8 -> (N, D) float32 unit rows."""
        images = np.asarray(images)
        if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
            raise BackendError(f"classical descriptor needs (N, H, W, 3) uint8 images, got "
                               f"{images.shape} {images.dtype}")
        if len(images) == 0:
            return np.zeros((0, self.dim), np.float32)
        return np.concatenate([self._batch(images[i:i + BATCH]) for i in range(0, len(images), BATCH)])

    def _batch(self, images: np.ndarray) -> np.ndarray:
        """(n, H, W, 3) uint8 -> (n, D) float32. Resize and Sobel run per image (OpenCV), the pixel
        arithmetic and the histograms on the whole batch; each image's numbers are the ones a per-image
        pass computes (element-wise operations, and bincount sums in pixel order within each image)."""
        cfg, S = self.cfg, self.cfg.image_size_px
        small = np.stack([cv2.resize(im, (S, S), interpolation=cv2.INTER_AREA) for im in images])
        im = small.astype(np.float32) / 255.0
        gray = im @ np.array([0.299, 0.587, 0.114], np.float32)
        gx = np.stack([cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3) for g in gray])
        gy = np.stack([cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3) for g in gray])
        mag = np.sqrt(gx * gx + gy * gy)
        ang = _mod_pi(np.arctan2(gy, gx))  # unsigned: robust to which side is brighter
        g, gc = cfg.grid, _coarse(cfg.grid)
        fine, coarse = orientation_grids(mag, ang, (g, gc), cfg.orientation_bins)
        colour = colour_grids(im, g, cfg.colour_bins)
        out = np.empty((len(images), self.dim), np.float32)
        for i in range(len(images)):
            v = np.concatenate([_part(fine[i], 1.0), _part(coarse[i], COARSE_WEIGHT),
                                _part(colour[i], COLOUR_WEIGHT)])
            out[i] = v / max(float(np.linalg.norm(v)), 1e-12)
        return out


def _mod_pi(x: np.ndarray) -> np.ndarray:
    """``np.mod(x, np.pi)`` for float32 ``x`` in [-π, π] (arctan2's range), without the slow float modulo:
    the same values (``-0.0`` may stay ``-0.0`` where np.mod gives ``+0.0``, which no later step can see)."""
    pi = np.float32(np.pi)
    return np.where(x < 0, x + pi, np.where(x >= pi, np.float32(0), x))


def _coarse(grid: int) -> int:
    return max(1, grid // 2)


@functools.lru_cache(maxsize=8)
def _bin_base(N: int, S: int, grid: int, bins: int, parts: int = 1) -> np.ndarray:
    """(N, S, S) int64 ``image * parts·grid²·bins + cell * bins``: the first bin of each pixel's cell in a
    batched bincount, with cell of pixel (row r, col c) = (r*grid//S, c*grid//S) as ``r_cell * grid +
    c_cell`` (``parts`` histograms per image side by side). Cached per batch shape (read-only)."""
    cells = np.arange(S) * grid // S
    cell = (cells[:, None] * grid + cells[None, :]).astype(np.int64) * bins
    base = cell[None] + (np.arange(N, dtype=np.int64) * (parts * grid * grid * bins))[:, None, None]
    base.setflags(write=False)
    return base


def _batch_bincount(base: np.ndarray, index: np.ndarray, weights: np.ndarray | None, n: int) -> np.ndarray:
    """Per-image bincount (N, n) of bins ``base + index`` (:func:`_bin_base`): one bincount for the batch,
    each bin still summing its own image's values in pixel order (so equal to per-image bincounts)."""
    N = len(base)
    return np.bincount((base + index).reshape(-1), None if weights is None else weights.reshape(-1),
                       N * n).reshape(N, n)


def _soft_bins(lo: np.ndarray, bins: int) -> tuple[np.ndarray, np.ndarray]:
    """``mod(lo, bins)``, ``mod(lo + 1, bins)`` as int64 for integer-valued float ``lo``; without integer
    division when ``lo`` lies in [-1, bins - 1] (always, for angles in [0, π])."""
    lo_i = lo.astype(np.int64)
    if lo_i.size and (lo_i.min() < -1 or lo_i.max() > bins - 1):
        return lo_i % bins, (lo_i + 1) % bins
    b0 = lo_i
    b0 += bins * (lo_i < 0)
    b1 = b0 + 1  # = mod(lo + 1, bins): lo = -1 and lo = bins - 1 both give b0 = bins - 1, b1 = 0
    b1 -= bins * (b1 == bins)
    return b0, b1


def orientation_grids(mag: np.ndarray, ang: np.ndarray, grids: tuple[int, ...], bins: int) -> list[np.ndarray]:
    """Magnitude-weighted orientation histograms, linear soft-binning, for each grid size in ``grids``:
    (N, grid*grid*bins) float64 each.

    ``mag``, ``ang`` (N, S, S); ``ang`` in [0, π). Cell of pixel (row r, col c) = (r*grid//S, c*grid//S).
    The soft-binning and the weights (as float64, what bincount sums) are computed once for all grid sizes.
    """
    N, S = mag.shape[:2]
    pos = ang / np.pi * bins - 0.5
    lo = np.floor(pos)
    frac = pos - lo
    b0, b1 = _soft_bins(lo, bins)
    w0, w1 = (mag * (1 - frac)).astype(np.float64), (mag * frac).astype(np.float64)
    out = []
    for grid in grids:
        base = _bin_base(N, S, grid, bins)
        n = grid * grid * bins
        h = _batch_bincount(base, b0, w0, n)
        h += _batch_bincount(base, b1, w1, n)
        out.append(h)
    return out


def orientation_grid(mag: np.ndarray, ang: np.ndarray, grid: int, bins: int) -> np.ndarray:
    """One image's (S, S) ``mag``, ``ang``: (grid*grid*bins,) float64 (see :func:`orientation_grids`)."""
    return orientation_grids(mag[None], ang[None], (grid,), bins)[0][0]


def colour_grids(im: np.ndarray, grid: int, bins: int) -> np.ndarray:
    """Per-cell histograms of three colour channels (normalised r, g, and brightness) of (N, S, S, 3)
    float images: (N, grid²·3·bins) float64. Counts, so one bincount over the three channels' keys gives
    exactly the per-channel bincounts."""
    N, S = im.shape[:2]
    total = (im[..., 0] + im[..., 1]) + im[..., 2] + 1e-3  # = im.sum(axis=-1) + 1e-3 (same order)
    n = grid * grid * bins
    base = _bin_base(N, S, grid, bins, parts=3)
    keys = np.empty((3,) + base.shape, dtype=np.int64)
    for c in range(2):  # chromaticity (r, g) lives mostly in [0, 2/3]; clipped below 1, so bin <= bins - 1
        x = np.clip(im[..., c] / total * 1.5, 0, 0.999)
        x *= bins
        np.add(base, x.astype(np.int8), out=keys[c])
    b = (total / 3.0 * bins).astype(np.int8)
    np.add(base, np.clip(b, 0, bins - 1, out=b), out=keys[2])
    for c in range(1, 3):
        keys[c] += c * n
    # keys[c] = image * 3n + c * n + cell * bins + bin: the per-channel histograms side by side
    return np.bincount(keys.reshape(-1), minlength=N * 3 * n).reshape(N, 3 * n).astype(np.float64)


def colour_grid(im: np.ndarray, grid: int, bins: int) -> np.ndarray:
    """One (S, S, 3) image: (grid²·3·bins,) (see :func:`colour_grids`)."""
    return colour_grids(im[None], grid, bins)[0]


def _part(h: np.ndarray, weight: float) -> np.ndarray:
    """Hellinger-normalise, remove ``CENTRE`` of the uniform direction, L2, weight."""
    v = np.sqrt(np.maximum(h, 0.0))
    v = v / max(float(np.linalg.norm(v)), 1e-12)
    u = np.full_like(v, 1.0 / np.sqrt(len(v)))
    v = v - CENTRE * (v @ u) * u
    n = float(np.linalg.norm(v))
    return weight * (v / n if n > 1e-12 else v)
