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

import cv2
import numpy as np

from rigor.config.backends import ClassicalDescriptorConfig
from rigor.errors import BackendError

VERSION = 1
CENTRE = 1.0  # fraction of the uniform direction removed from each part (calibration, see docstring)
COLOUR_WEIGHT = 1.2  # weight of the colour part relative to the gradient parts
COARSE_WEIGHT = 0.8  # weight of the coarse gradient grid relative to the fine one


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
        return np.stack([self._one(im) for im in images]).astype(np.float32)

    def _one(self, image: np.ndarray) -> np.ndarray:
        cfg, S = self.cfg, self.cfg.image_size_px
        im = cv2.resize(image, (S, S), interpolation=cv2.INTER_AREA).astype(np.float32) / 255.0
        gray = im @ np.array([0.299, 0.587, 0.114], np.float32)
        gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(gray, cv2.CV_32F, 0, 1, ksize=3)
        mag = np.sqrt(gx * gx + gy * gy)
        ang = np.mod(np.arctan2(gy, gx), np.pi)  # unsigned: robust to which side is brighter
        g, gc = cfg.grid, _coarse(cfg.grid)
        parts = [_part(orientation_grid(mag, ang, g, cfg.orientation_bins), 1.0),
                 _part(orientation_grid(mag, ang, gc, cfg.orientation_bins), COARSE_WEIGHT),
                 _part(colour_grid(im, g, cfg.colour_bins), COLOUR_WEIGHT)]
        v = np.concatenate(parts)
        return v / max(float(np.linalg.norm(v)), 1e-12)


def _coarse(grid: int) -> int:
    return max(1, grid // 2)


def orientation_grid(mag: np.ndarray, ang: np.ndarray, grid: int, bins: int) -> np.ndarray:
    """Magnitude-weighted orientation histograms, linear soft-binning: (grid*grid*bins,) float64.

    ``mag``, ``ang`` (S, S); ``ang`` in [0, π). Cell of pixel (row r, col c) = (r*grid//S, c*grid//S).
    """
    S = mag.shape[0]
    pos = ang / np.pi * bins - 0.5
    lo = np.floor(pos)
    frac = pos - lo
    b0 = np.mod(lo, bins).astype(np.int64)
    b1 = np.mod(lo + 1, bins).astype(np.int64)
    cells = (np.arange(S) * grid // S)
    cell = (cells[:, None] * grid + cells[None, :]).astype(np.int64)
    n = grid * grid * bins
    h = np.bincount((cell * bins + b0).ravel(), (mag * (1 - frac)).ravel(), n)
    h += np.bincount((cell * bins + b1).ravel(), (mag * frac).ravel(), n)
    return h


def colour_grid(im: np.ndarray, grid: int, bins: int) -> np.ndarray:
    """Per-cell histograms of three colour channels (normalised r, g, and brightness): (grid²·3·bins,)."""
    S = im.shape[0]
    total = im.sum(axis=-1) + 1e-3
    chans = np.stack([im[..., 0] / total, im[..., 1] / total, total / 3.0], axis=-1)
    chans[..., :2] = np.clip(chans[..., :2] * 1.5, 0, 0.999)  # chromaticity lives mostly in [0, 2/3]
    idx = np.clip((chans * bins).astype(np.int64), 0, bins - 1)
    cells = np.arange(S) * grid // S
    cell = (cells[:, None] * grid + cells[None, :]).astype(np.int64)
    out = [np.bincount((cell * bins + idx[..., c]).ravel(), minlength=grid * grid * bins) for c in range(3)]
    return np.concatenate(out).astype(np.float64)


def _part(h: np.ndarray, weight: float) -> np.ndarray:
    """Hellinger-normalise, remove ``CENTRE`` of the uniform direction, L2, weight."""
    v = np.sqrt(np.maximum(h, 0.0))
    v = v / max(float(np.linalg.norm(v)), 1e-12)
    u = np.full_like(v, 1.0 / np.sqrt(len(v)))
    v = v - CENTRE * (v @ u) * u
    n = float(np.linalg.norm(v))
    return weight * (v / n if n > 1e-12 else v)
