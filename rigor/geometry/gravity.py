"""The plane orthogonal to gravity, and height, in rigor's two gravity-aligned frames.

Convention: a *y-down* frame (the panorama frame P, and so a reconstruction's world = block 0's camera frame
of a gravity-aligned panorama) has gravity along +y: its ground plane is (x, z) and height is -y. A *z-up*
frame (the ground truth's world, the floor plans) has its ground plane (x, y) and height +z. Both plane
bases are right-handed with height: ``e_a x e_b = up``, so plotting (a, b) as (horizontal, vertical) is the
view from above (never a mirror image).
"""
from __future__ import annotations

from typing import Literal

import numpy as np

Frame = Literal["y-down", "z-up"]
# (plane axis a, plane axis b, height axis, height sign) per frame; x cross z = -y (up in y-down frames).
_AXES = {"y-down": (0, 2, 1, -1.0), "z-up": (0, 1, 2, 1.0)}


def up_vector(frame: Frame) -> np.ndarray:
    """Unit vector (3,) float64 against gravity in ``frame``."""
    a, b, h, sign = _axes(frame)
    up = np.zeros(3)
    up[h] = sign
    return up


def points_to_plane(points: np.ndarray, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
    """Points (..., 3) in ``frame`` (metres) -> ground-plane coordinates (..., 2) and height (...,), metres.

    Seen from above: the first coordinate to the right, the second up the page."""
    a, b, h, sign = _axes(frame)
    p = np.asarray(points, dtype=np.float64)
    return np.stack([p[..., a], p[..., b]], axis=-1), sign * p[..., h]


def _axes(frame: str) -> tuple[int, int, int, float]:
    if frame not in _AXES:
        raise ValueError(f"frame must be one of {sorted(_AXES)}, got {frame!r}")
    return _AXES[frame]
