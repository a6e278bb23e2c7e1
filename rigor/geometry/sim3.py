"""Similarity transforms.

Convention: ``S_a_b = Sim3(s, R, t)`` maps a point x in frame b to frame a as ``x -> s R x + t``.
Composition ``S_a_b @ S_b_c = S_a_c``. 4x4 form ``[[s R, t], [0, 1]]``. (gtsam's ``Similarity3`` differs:
convert only in ``rigor/method/graph.py``.)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rigor.geometry.so3 import proj_so3, so3_exp, so3_log


@dataclass(frozen=True)
class Sim3:
    """A similarity ``x -> s R x + t``. ``s`` > 0 float, ``R`` (3, 3) float64, ``t`` (3,) float64."""

    s: float
    R: np.ndarray
    t: np.ndarray

    @staticmethod
    def identity() -> "Sim3":
        return Sim3(1.0, np.eye(3), np.zeros(3))

    def __matmul__(self, other: "Sim3") -> "Sim3":
        return Sim3(self.s * other.s, self.R @ other.R, self.s * self.R @ other.t + self.t)

    def inverse(self) -> "Sim3":
        Rt = self.R.T
        return Sim3(1.0 / self.s, Rt, -(Rt @ self.t) / self.s)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Transform points (..., 3) -> (..., 3)."""
        return self.s * (np.asarray(points) @ self.R.T) + self.t

    def matrix(self) -> np.ndarray:
        """(4, 4) float64 ``[[s R, t], [0, 1]]``."""
        M = np.eye(4)
        M[:3, :3] = self.s * self.R
        M[:3, 3] = self.t
        return M

    def apply_pose(self, T_b_cam: np.ndarray) -> np.ndarray:
        """Move rigid camera poses (..., 4, 4) from frame b to frame a: rotation ``R @ R_cam``,
        centre ``s R c + t`` (the result stays rigid; the scale goes into the centre)."""
        T = np.array(T_b_cam, dtype=np.float64, copy=True)
        T[..., :3, :3] = self.R @ T[..., :3, :3]
        T[..., :3, 3] = self.apply(T[..., :3, 3])
        return T

    def to_json(self) -> dict:
        return {"s": float(self.s), "R": self.R.tolist(), "t": self.t.tolist()}

    @staticmethod
    def from_json(d: dict) -> "Sim3":
        return Sim3(float(d["s"]), np.asarray(d["R"], dtype=np.float64), np.asarray(d["t"], dtype=np.float64))


def sim3_from_matrix(M: np.ndarray) -> Sim3:
    """(4, 4) ``[[s R, t], [0, 1]]`` -> :class:`Sim3` (scale from the cube root of the determinant)."""
    M = np.asarray(M, dtype=np.float64)
    A = M[:3, :3]
    s = float(np.cbrt(np.linalg.det(A)))
    return Sim3(s, proj_so3(A / s), M[:3, 3].copy())


def sim3_log(S: Sim3) -> np.ndarray:
    """Approximate tangent vector (7,) ``[ω(3), t(3), log s]`` used for residual diagnostics."""
    return np.concatenate([so3_log(S.R), S.t, [np.log(S.s)]])


def sim3_exp_approx(xi: np.ndarray) -> Sim3:
    """Inverse of :func:`sim3_log` (translation taken as is)."""
    xi = np.asarray(xi, dtype=np.float64)
    return Sim3(float(np.exp(xi[6])), so3_exp(xi[:3]), xi[3:6].copy())


def umeyama(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None,
            with_scale: bool = True) -> Sim3:
    """Least-squares similarity (Umeyama 1991) with ``dst ≈ s R src + t``.

    ``src``, ``dst``: (N, 3) float; ``weights``: (N,) >= 0 or None. ``with_scale=False`` gives the rigid
    SE(3) fit (s = 1). Raises ValueError for fewer than 3 points or zero weight.
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.shape != dst.shape or src.ndim != 2 or src.shape[1] != 3 or len(src) < 3:
        raise ValueError(f"umeyama needs matching (N>=3, 3) arrays, got {src.shape} and {dst.shape}")
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=np.float64)
    wsum = w.sum()
    if not np.isfinite(wsum) or wsum <= 0:
        raise ValueError("umeyama needs a positive total weight")
    w = w / wsum
    mu_s = w @ src
    mu_d = w @ dst
    xs = src - mu_s
    xd = dst - mu_d
    C = (xd * w[:, None]).T @ xs
    U, D, Vt = np.linalg.svd(C)
    E = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        E[2, 2] = -1.0
    R = U @ E @ Vt
    if with_scale:
        var_s = float(w @ np.sum(xs * xs, axis=1))
        s = float(np.trace(np.diag(D) @ E) / var_s) if var_s > 0 else 1.0
    else:
        s = 1.0
    t = mu_d - s * R @ mu_s
    return Sim3(s, R, t)
