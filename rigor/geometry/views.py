"""The virtual rig: four perspective views per panorama, and gravity-aligned panorama poses.

Convention: view v has yaw ``90°·v`` and rotation ``Q_v = R_pano_cam`` (camera -> panorama frame). Views go
front (0), left (1), back (2), right (3), as in the paper's rig: view 1's optical axis is view 0's -x
(image left). In the y-down panorama frame this is ``Q_v = R_y(-90°·v)``; the reference's invariant
``Q_0^T Q_v = R_y(-90°·v)`` holds with Q_0 = I. This module is the only owner of ``Q_v``: the renderer,
rig fitting and the simulator all call :func:`view_rotation`.

World frames are z-up (as the Hilti ground truth). A gravity-aligned panorama with heading ψ (radians,
counter-clockwise from world +x about +z) has ``R_world_pano`` with columns right = (sin ψ, -cos ψ, 0),
down = (0, 0, -1), forward = (cos ψ, sin ψ, 0).
"""
from __future__ import annotations

import numpy as np

from rigor.geometry.so3 import rot_y

N_VIEWS = 4
VIEW_YAWS_DEG = (0.0, 90.0, 180.0, 270.0)


def view_rotation(view_index: int) -> np.ndarray:
    """``Q_v = R_pano_cam`` (3, 3) float64 of view ``view_index`` in 0..3."""
    if not 0 <= int(view_index) < N_VIEWS:
        raise ValueError(f"view index must be 0..3, got {view_index}")
    return rot_y(-np.radians(VIEW_YAWS_DEG[int(view_index)]))


def view_rotations() -> np.ndarray:
    """All four ``Q_v``: (4, 3, 3) float64."""
    return np.stack([view_rotation(v) for v in range(N_VIEWS)])


def pano_rotation_from_heading(heading_rad: float) -> np.ndarray:
    """``R_world_pano`` (3, 3) of a gravity-aligned panorama in a z-up world (see module docstring)."""
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    right = np.array([s, -c, 0.0])
    down = np.array([0.0, 0.0, -1.0])
    forward = np.array([c, s, 0.0])
    return np.stack([right, down, forward], axis=1)


def view_poses_from_pano(T_world_pano: np.ndarray) -> np.ndarray:
    """Camera-to-world poses of the four views of panoramas (..., 4, 4) -> (..., 4, 4, 4)."""
    T = np.asarray(T_world_pano, dtype=np.float64)
    Q = view_rotations()
    out = np.broadcast_to(T[..., None, :, :], T.shape[:-2] + (4, 4, 4)).copy()
    out[..., :3, :3] = T[..., None, :3, :3] @ Q
    return out
