"""Rotations.

Convention: a rotation matrix ``R_a_b`` (3, 3) float64 maps coordinates in frame b into frame a.
Quaternions are Hamilton, stored ``(x, y, z, w)`` (TUM order).
"""
from __future__ import annotations

import numpy as np


def rot_x(theta_rad: float) -> np.ndarray:
    """Rotation about +x by ``theta_rad`` (right-handed). Returns (3, 3) float64."""
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(theta_rad: float) -> np.ndarray:
    """Rotation about +y by ``theta_rad``; maps +z to (sin θ, 0, cos θ). Returns (3, 3) float64."""
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(theta_rad: float) -> np.ndarray:
    """Rotation about +z by ``theta_rad``; maps +x to (cos θ, sin θ, 0). Returns (3, 3) float64."""
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def proj_so3(M: np.ndarray) -> np.ndarray:
    """Nearest rotation (Frobenius) to ``M`` (..., 3, 3), by SVD with a determinant fix."""
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=np.float64))
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.broadcast_to(np.eye(3), U.shape).copy()
    D[..., 2, 2] = d
    return U @ D @ Vt


def so3_exp(omega: np.ndarray) -> np.ndarray:
    """Rodrigues: axis-angle vector ``omega`` (3,) in radians -> (3, 3) rotation."""
    omega = np.asarray(omega, dtype=np.float64)
    theta = float(np.linalg.norm(omega))
    W = np.array([[0, -omega[2], omega[1]], [omega[2], 0, -omega[0]], [-omega[1], omega[0], 0]])
    if theta < 1e-12:
        return np.eye(3) + W
    return np.eye(3) + np.sin(theta) / theta * W + (1 - np.cos(theta)) / theta**2 * (W @ W)


def so3_exp_batch(omega: np.ndarray) -> np.ndarray:
    """Rodrigues, vectorized: axis-angle vectors ``omega`` (N, 3) rad -> (N, 3, 3) float64 rotations (same
    convention as :func:`so3_exp`)."""
    w = np.asarray(omega, dtype=np.float64).reshape(-1, 3)
    th = np.linalg.norm(w, axis=1)
    W = np.zeros((len(w), 3, 3))
    W[:, 0, 1], W[:, 0, 2], W[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    W -= np.swapaxes(W, 1, 2)
    small = th < 1e-8  # series limits: sin(t)/t -> 1, (1 - cos t)/t^2 -> 1/2
    ts = np.where(small, 1.0, th)
    a = np.where(small, 1.0, np.sin(ts) / ts)[:, None, None]
    b = np.where(small, 0.5, (1 - np.cos(ts)) / ts**2)[:, None, None]
    return np.eye(3) + a * W + b * (W @ W)


def so3_log(R: np.ndarray) -> np.ndarray:
    """Inverse of :func:`so3_exp`: (3, 3) rotation -> axis-angle (3,), angle in [0, π]."""
    R = np.asarray(R, dtype=np.float64)
    cos_t = float(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])  # 2 sin θ n
    sin_t = 0.5 * float(np.linalg.norm(w))
    # atan2 keeps θ accurate near 0 and π, where arccos of the trace loses half the digits
    # (that made |log R| wrong by ~1e-4 relative at θ = π - 2e-6).
    theta = float(np.arctan2(sin_t, cos_t))
    if sin_t < 1e-6 and cos_t < 0:
        # Near π the antisymmetric part vanishes: take the axis from the symmetric part
        # (R + R^T)/2 = cos θ I + (1 - cos θ) n n^T, and its sign from w (without that sign,
        # log(exp(ω)) returned -ω for about half the axes just below π).
        B = ((R + R.T) / 2.0 - cos_t * np.eye(3)) / (1.0 - cos_t)
        axis = B[np.argmax(np.diag(B))]
        axis = axis / np.linalg.norm(axis)
        if w @ axis < 0:
            axis = -axis
        return theta * axis
    if sin_t < 1e-12:
        return 0.5 * w
    return theta / (2.0 * sin_t) * w


def rotation_angle_deg(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Geodesic angle between rotations (..., 3, 3), in degrees."""
    M = np.swapaxes(np.asarray(R_a), -1, -2) @ np.asarray(R_b)
    cos_t = np.clip((np.trace(M, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    return np.degrees(np.arccos(cos_t))


def quat_xyzw_from_matrix(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation -> (..., 4) unit quaternion (x, y, z, w) with w >= 0."""
    R = np.asarray(R, dtype=np.float64)
    flat = R.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for i, m in enumerate(flat):
        t = np.trace(m)
        if t > 0:
            s = np.sqrt(t + 1.0) * 2
            q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
        else:
            k = int(np.argmax(np.diag(m)))
            j, l = (k + 1) % 3, (k + 2) % 3
            s = np.sqrt(1.0 + m[k, k] - m[j, j] - m[l, l]) * 2
            q = [0.0, 0.0, 0.0, (m[l, j] - m[j, l]) / s]
            q[k] = 0.25 * s
            q[j] = (m[j, k] + m[k, j]) / s
            q[l] = (m[l, k] + m[k, l]) / s
        q = np.asarray(q)
        q = q / np.linalg.norm(q)
        out[i] = q if q[3] >= 0 else -q
    return out.reshape(R.shape[:-2] + (4,))


def matrix_from_quat_xyzw(q: np.ndarray) -> np.ndarray:
    """(..., 4) quaternion (x, y, z, w), normalised here -> (..., 3, 3) rotation."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = np.moveaxis(q, -1, 0)
    R = np.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    ], axis=-1)
    return R.reshape(q.shape[:-1] + (3, 3))
