"""Equirectangular panoramas.

Convention (panorama frame P, gravity-aligned): x right, y **down** (gravity), z forward, i.e. the OpenCV
frame of view 0 with zero pitch and roll. Longitude ``lon = atan2(x, z)`` in [-π, π) grows to the right
(+x); latitude ``lat = asin(y)`` grows downwards. Column i covers lon in [-π + 2π i/W, -π + 2π (i+1)/W):
its centre is ``lon = 2π (i + 0.5)/W - π``, so lon = 0 lies on the boundary between the two middle columns.
Row j's centre is ``lat = π (j + 0.5)/H - π/2`` (row 0 looks up). Continuous pixel coordinates follow the
camera convention: pixel (i, j) is centred at (i, j).
"""
from __future__ import annotations

import numpy as np


def equirect_pixels_to_dirs(u: np.ndarray, v: np.ndarray, width: int, height: int) -> np.ndarray:
    """Continuous pixel coordinates (column u, row v) -> unit directions (..., 3) in the panorama frame."""
    lon = (np.asarray(u, dtype=np.float64) + 0.5) / width * 2.0 * np.pi - np.pi
    lat = (np.asarray(v, dtype=np.float64) + 0.5) / height * np.pi - np.pi / 2.0
    c = np.cos(lat)
    return np.stack([c * np.sin(lon), np.sin(lat), c * np.cos(lon)], axis=-1)


def dirs_to_equirect_pixels(d: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Directions (..., 3) in the panorama frame (any norm > 0) -> continuous (u, v), u in [-0.5, W-0.5)."""
    d = np.asarray(d, dtype=np.float64)
    n = np.linalg.norm(d, axis=-1)
    lon = np.arctan2(d[..., 0], d[..., 2])
    lat = np.arcsin(np.clip(d[..., 1] / n, -1.0, 1.0))
    u = (lon + np.pi) / (2.0 * np.pi) * width - 0.5
    v = (lat + np.pi / 2.0) / np.pi * height - 0.5
    return u, v


def equirect_dirs(width: int, height: int) -> np.ndarray:
    """Unit directions of every pixel centre: (H, W, 3) float64 in the panorama frame."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    return equirect_pixels_to_dirs(u, v, width, height)
