"""Rigid poses as 4x4 matrices.

Convention: ``T_world_cam`` (..., 4, 4) float64 is camera-to-world: ``x_world = R x_cam + c`` with the
camera centre ``c = T[:3, 3]``. ``T_a_b`` maps frame b into frame a.
"""
from __future__ import annotations

import numpy as np


def pose_from_rt(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(…, 3, 3) rotation and (…, 3) translation -> (…, 4, 4) pose."""
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert_pose(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid poses (…, 4, 4), exact for orthonormal rotations."""
    T = np.asarray(T, dtype=np.float64)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    t = -(Rt @ T[..., :3, 3:4])[..., 0]
    return pose_from_rt(Rt, t)


def w2c_to_c2w(extrinsics: np.ndarray) -> np.ndarray:
    """World-to-camera (…, 3, 4) or (…, 4, 4) (DA3's output) -> camera-to-world (…, 4, 4)."""
    E = np.asarray(extrinsics, dtype=np.float64)
    if E.shape[-2] == 3:
        E = pose_from_rt(E[..., :3, :3], E[..., :3, 3])
    return np.linalg.inv(E)
