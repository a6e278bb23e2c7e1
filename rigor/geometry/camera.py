"""Pinhole cameras.

Convention: OpenCV camera frame (x right, y down, z forward). Pixel (u, v) = (column, row); the centre of
pixel (i, j) is at continuous coordinate (i, j) exactly (it covers [i-0.5, i+0.5)), so a centred principal
point is ``cx = (W-1)/2``. Depth is z-depth along the optical axis.
"""
from __future__ import annotations

import numpy as np


def intrinsics_from_hfov(width: int, height: int, hfov_deg: float) -> np.ndarray:
    """(3, 3) K with square pixels, ``fx = W / (2 tan(hfov/2))`` and a centred principal point."""
    f = width / (2.0 * np.tan(np.radians(hfov_deg) / 2.0))
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def scale_intrinsics(K: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """K for an image resized by (sx, sy), consistent with the pixel-centre convention above."""
    K2 = np.array(K, dtype=np.float64, copy=True)
    K2[0, 0] *= sx
    K2[1, 1] *= sy
    K2[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
    K2[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
    return K2


def pixel_rays(K: np.ndarray, height: int, width: int) -> np.ndarray:
    """Unnormalised camera rays ``K^-1 [u, v, 1]`` for every pixel: (H, W, 3) float64, z = 1."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    Kinv = np.linalg.inv(K)
    pix = np.stack([u, v, np.ones_like(u)], axis=-1)
    return pix @ Kinv.T


def backproject_depth(depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """World points of a z-depth map: ``X = R (K^-1 [u, v, 1] d) + c``.

    ``depth`` (H, W) float, ``K`` (3, 3), ``T_world_cam`` (4, 4) camera-to-world. Returns (H, W, 3) float64.
    """
    H, W = depth.shape
    X_cam = pixel_rays(K, H, W) * depth[..., None]
    return X_cam @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]


def project_points(X_cam: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Camera-frame points (..., 3) -> pixel coordinates (..., 2) (no visibility test)."""
    x = X_cam @ np.asarray(K).T
    return x[..., :2] / x[..., 2:3]
