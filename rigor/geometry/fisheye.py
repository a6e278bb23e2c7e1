"""Fisheye camera models of a Kalibr calibration: ``equidistant`` (Kannala-Brandt, OpenCV's fisheye model,
Kalibr's ``pinhole`` + ``equidistant``) and ``eucm`` (enhanced unified camera model).

Convention: OpenCV camera frame (x right, y down, z forward), pixel (u, v) = (column, row) with the centre of
pixel (i, j) at (i, j) (as ``rigor.geometry.camera``). ``theta`` is the angle between a ray and the optical
axis (+z). Every function is pure numpy and vectorised over leading dimensions.

- equidistant: ``intrinsics = (fx, fy, cx, cy)``, ``distortion = (k1, k2, k3, k4)``;
  ``theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)``,
  ``u = fx theta_d x / r + cx`` with ``r = sqrt(x^2 + y^2)`` (same for v).
- eucm: ``intrinsics = (alpha, beta, fx, fy, cx, cy)``, no distortion;
  ``d = sqrt(beta (x^2 + y^2) + z^2)``, ``u = fx x / (alpha d + (1 - alpha) z) + cx``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MODELS = ("equidistant", "eucm")
_NEWTON_ITERS = 12


@dataclass(frozen=True)
class FisheyeModel:
    """One camera's projection: ``model`` in MODELS, ``intrinsics`` and ``distortion`` as in the module
    docstring, ``size`` = (width, height) pixels."""

    model: str
    intrinsics: tuple[float, ...]
    distortion: tuple[float, ...]
    size: tuple[int, int]

    def scaled(self, factor: float) -> "FisheyeModel":
        """The same lens for an image resized by ``factor`` (focal x factor, centre by the pixel-centre
        rule ``c' = (c + 0.5) factor - 0.5``); size rounded."""
        i = list(self.intrinsics)
        off = 0 if self.model == "equidistant" else 2
        i[off], i[off + 1] = i[off] * factor, i[off + 1] * factor
        i[off + 2], i[off + 3] = (i[off + 2] + 0.5) * factor - 0.5, (i[off + 3] + 0.5) * factor - 0.5
        size = (int(round(self.size[0] * factor)), int(round(self.size[1] * factor)))
        return FisheyeModel(self.model, tuple(i), self.distortion, size)


def project(cam: FisheyeModel, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points or rays (..., 3) in the camera frame -> (u, v, theta) pixel coordinates and the angle to the
    optical axis (rad), float64. Where the model cannot project (behind an EUCM's valid cone) u, v are NaN."""
    X = np.asarray(X, dtype=np.float64)
    x, y, z = X[..., 0], X[..., 1], X[..., 2]
    r = np.hypot(x, y)
    theta = np.arctan2(r, z)
    if cam.model == "equidistant":
        fx, fy, cx, cy = cam.intrinsics
        k1, k2, k3, k4 = cam.distortion
        t2 = theta * theta
        theta_d = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(r > 1e-12, theta_d / np.maximum(r, 1e-300), 1.0 / np.maximum(z, 1e-300))
        return fx * s * x + cx, fy * s * y + cy, theta
    if cam.model == "eucm":
        alpha, beta, fx, fy, cx, cy = cam.intrinsics
        d = np.sqrt(beta * r * r + z * z)
        denom = alpha * d + (1 - alpha) * z
        w = alpha / (1 - alpha) if alpha <= 0.5 else (1 - alpha) / alpha
        ok = (z > -w * d) & (denom > 1e-12)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(ok, fx * x / denom + cx, np.nan)
            v = np.where(ok, fy * y / denom + cy, np.nan)
        return u, v, theta
    raise ValueError(f"unknown fisheye model {cam.model!r}; use one of {MODELS}")


def unproject(cam: FisheyeModel, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates -> (unit rays (..., 3) in the camera frame, valid (...) bool). Invalid rays are NaN.

    equidistant: theta from theta_d by Newton's method (valid while theta_d(theta) is increasing);
    eucm: the closed form of the model."""
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    if cam.model == "equidistant":
        fx, fy, cx, cy = cam.intrinsics
        k1, k2, k3, k4 = cam.distortion
        mx, my = (u - cx) / fx, (v - cy) / fy
        theta_d = np.hypot(mx, my)
        theta = theta_d.copy()
        for _ in range(_NEWTON_ITERS):
            t2 = theta * theta
            f = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))) - theta_d
            df = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
            theta = theta - f / np.where(np.abs(df) > 1e-9, df, 1e-9)
        t2 = theta * theta
        df = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
        resid = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))) - theta_d
        valid = (df > 0) & (np.abs(resid) < 1e-9) & (theta >= 0) & (theta < np.pi)
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.where(theta_d > 1e-12, np.sin(theta) / np.maximum(theta_d, 1e-300), 1.0)
        rays = np.stack([mx * s, my * s, np.cos(theta)], axis=-1)
    elif cam.model == "eucm":
        alpha, beta, fx, fy, cx, cy = cam.intrinsics
        mx, my = (u - cx) / fx, (v - cy) / fy
        r2 = mx * mx + my * my
        inside = 1 - (2 * alpha - 1) * beta * r2
        valid = inside >= 0
        with np.errstate(invalid="ignore"):
            mz = (1 - beta * alpha * alpha * r2) / (alpha * np.sqrt(np.maximum(inside, 0)) + (1 - alpha))
        rays = np.stack([mx, my, mz], axis=-1)
        rays = rays / np.linalg.norm(rays, axis=-1, keepdims=True)
    else:
        raise ValueError(f"unknown fisheye model {cam.model!r}; use one of {MODELS}")
    rays = np.where(valid[..., None], rays, np.nan)
    return rays, valid
