"""Render stage: four perspective views per gravity-aligned equirect panorama (paper §3.1).

View v looks along yaw ``90°·v`` with rotation ``Q_v = rigor.geometry.views.view_rotation(v)``
(camera -> panorama frame); its pinhole K comes from :func:`view_intrinsics`. Pixel centres follow the one
convention of ``rigor.geometry`` (pixel (i, j) centred at (i, j)) on both sides of the remap, so unlike the
reference renderer there is no half-pixel shift between the equirect and the views (docs/conventions.md).

Shapes: panorama (H, W[, C]) with W = 2 H; views (4, h, w[, C]) with (w, h) = (width_px, height_px).
The sampling maps are computed once per (panorama size, config) and cached; remapping uses OpenCV,
wrapping horizontally across the ±180° seam and clamping vertically at the poles.
"""
from __future__ import annotations

import functools
import logging
from typing import Literal

import cv2
import numpy as np

from rigor.config.stages import RenderConfig
from rigor.errors import CaptureError
from rigor.geometry.camera import intrinsics_from_hfov, pixel_rays
from rigor.geometry.equirect import dirs_to_equirect_pixels
from rigor.geometry.views import N_VIEWS, view_rotation

log = logging.getLogger(__name__)

# Stage declaration (rigor/pipeline/stage_keys.py): bump VERSION when the output changes; the unit key
# covers every config section listed here.
VERSION = "1"
CONFIG_SECTIONS = ("render",)

Interpolation = Literal["linear", "nearest"]
# dtypes cv2.remap handles natively; others go through a wider type (linear) or numpy indexing (nearest).
_CV_DTYPES = (np.uint8, np.uint16, np.int16, np.float32, np.float64)
_CV_MAX_CHANNELS = 4


def view_intrinsics(cfg: RenderConfig) -> np.ndarray:
    """(3, 3) float64 K of every rendered view: square pixels, hfov ``cfg.fov_deg``, centred principal point."""
    return intrinsics_from_hfov(cfg.width_px, cfg.height_px, cfg.fov_deg)


def view_maps(eq_width: int, eq_height: int, cfg: RenderConfig) -> tuple[np.ndarray, np.ndarray]:
    """Equirect sampling coordinates of every view pixel.

    Returns ``(map_x, map_y)``, each (4, h, w) float32 (read-only, cached): continuous equirect (column, row)
    of view pixel (u, v)'s ray ``Q_v K^-1 [u, v, 1]``. ``map_x`` lies in [-0.5, W - 0.5) (wrap at the seam),
    ``map_y`` in [-0.5, H - 0.5) before the renderer's clamp.
    """
    return _maps(int(eq_width), int(eq_height), float(cfg.fov_deg), int(cfg.width_px), int(cfg.height_px))


@functools.lru_cache(maxsize=4)  # one entry is ~10-40 MB at 2048x1024
def _maps(eq_w: int, eq_h: int, fov_deg: float, w: int, h: int) -> tuple[np.ndarray, np.ndarray]:
    K = intrinsics_from_hfov(w, h, fov_deg)
    rays = pixel_rays(K, h, w)  # (h, w, 3) camera frame, z = 1
    mx = np.empty((N_VIEWS, h, w), np.float32)
    my = np.empty((N_VIEWS, h, w), np.float32)
    for v in range(N_VIEWS):
        d_pano = rays @ view_rotation(v).T
        u, r = dirs_to_equirect_pixels(d_pano, eq_w, eq_h)
        mx[v], my[v] = u, r
    mx.setflags(write=False)
    my.setflags(write=False)
    log.debug("view maps built: %dx%d equirect -> 4 x %dx%d at %.1f deg", eq_w, eq_h, w, h, fov_deg)
    return mx, my


@functools.lru_cache(maxsize=4)  # one entry is ~10-40 MB at 2048x1024
def _remap_maps(eq_w: int, eq_h: int, fov_deg: float, w: int, h: int, nearest: bool):
    """Per view, maps ready for cv2.remap: fixed-point (linear) or integer-valued float32 (nearest).

    Rows are clamped to [0, H-1] (pole replicate); columns wrap through BORDER_WRAP. Nearest maps are
    rounded here (half up) so the result does not depend on OpenCV's rounding; they are also returned as
    int indices for dtypes OpenCV cannot remap.
    """
    mx, my = _maps(eq_w, eq_h, fov_deg, w, h)
    my = np.clip(my, 0.0, eq_h - 1.0)
    if nearest:
        ix = np.mod(np.floor(mx.astype(np.float64) + 0.5), eq_w).astype(np.int64)
        iy = np.clip(np.floor(my.astype(np.float64) + 0.5), 0, eq_h - 1).astype(np.int64)
        return [(ix[v].astype(np.float32), iy[v].astype(np.float32)) for v in range(N_VIEWS)], (ix, iy)
    return [cv2.convertMaps(mx[v], my[v], cv2.CV_16SC2) for v in range(N_VIEWS)], None


def _check_pano(pano: np.ndarray) -> None:
    if pano.ndim not in (2, 3) or pano.shape[0] < 2 or pano.shape[1] != 2 * pano.shape[0]:
        raise CaptureError(
            f"panorama of shape {pano.shape} is not a 2:1 equirect (H, W[, C]) with W = 2 H; "
            "pass a full 360x180 equirectangular image")


def equirect_to_views(pano: np.ndarray, cfg: RenderConfig, interpolation: Interpolation = "linear") -> np.ndarray:
    """Render the four views of one panorama.

    ``pano``: (H, W) or (H, W, C), any dtype, W = 2 H. Returns (4, h, w) or (4, h, w, C) of the same dtype.
    ``"linear"`` for images (integers are rounded and saturated), ``"nearest"`` for masks, labels and depth.
    Raises :class:`CaptureError` if the panorama is not 2:1.
    """
    pano = np.asarray(pano)
    _check_pano(pano)
    if interpolation not in ("linear", "nearest"):
        raise ValueError(f"interpolation must be 'linear' or 'nearest', got {interpolation!r}")
    H, W = pano.shape[:2]
    nearest = interpolation == "nearest" or pano.dtype == np.bool_
    maps, idx = _remap_maps(W, H, float(cfg.fov_deg), int(cfg.width_px), int(cfg.height_px), nearest)
    if nearest and pano.dtype.type not in _CV_DTYPES:
        ix, iy = idx
        return pano[iy, ix]  # exact for every dtype (bool, int64, float16, ...)
    work, back = _working_dtype(np.ascontiguousarray(pano))
    out = np.stack([_remap_channels(work, m1, m2, nearest) for m1, m2 in maps])
    return back(out)


def _working_dtype(pano: np.ndarray):
    """A cv2-compatible copy of ``pano`` and the function that brings results back to its dtype."""
    if pano.dtype.type in _CV_DTYPES:
        return pano, lambda x: x
    if np.issubdtype(pano.dtype, np.integer):
        info = np.iinfo(pano.dtype)
        return pano.astype(np.float64), lambda x: np.clip(np.rint(x), info.min, info.max).astype(pano.dtype)
    return pano.astype(np.float32), lambda x: x.astype(pano.dtype)


def _remap_channels(img: np.ndarray, m1: np.ndarray, m2: np.ndarray, nearest: bool) -> np.ndarray:
    """cv2.remap of (H, W[, C]) in chunks of at most 4 channels."""
    flag = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    if img.ndim == 2 or img.shape[2] <= _CV_MAX_CHANNELS:
        out = cv2.remap(img, m1, m2, flag, borderMode=cv2.BORDER_WRAP)
        return out[..., None] if img.ndim == 3 and out.ndim == 2 else out
    parts = [_remap_channels(np.ascontiguousarray(img[..., c:c + _CV_MAX_CHANNELS]), m1, m2, nearest)
             for c in range(0, img.shape[2], _CV_MAX_CHANNELS)]
    return np.concatenate(parts, axis=-1)


def equirect_mask_to_views(mask: np.ndarray, cfg: RenderConfig) -> np.ndarray:
    """Project an equirect mask (H, W) (bool, or nonzero = True) to the views: (4, h, w) bool, nearest."""
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise CaptureError(f"equirect mask of shape {mask.shape} must be 2-D (H, W) with W = 2 H")
    m = mask.astype(np.uint8) if mask.dtype == np.bool_ else (mask != 0).astype(np.uint8)
    return equirect_to_views(m, cfg, interpolation="nearest").astype(bool)
