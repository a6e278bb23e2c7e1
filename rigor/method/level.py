"""Level stage: the gravity direction from the IMU and the rotation that levels a stitched equirect
(reference §2 "levelling").

Filter (complementary, ``tau_s`` = 2 s, accelerometer gate ``accel_gate_sigma`` = 0.2): with ``g0 = |a_0|``,
per IMU sample ``dt = max(t_k - t_{k-1}, 1e-6)``, ``alpha = 1 - exp(-dt / tau)``,
``pred = Exp(-omega min(dt, 0.1)) normalize(g_lp)``, ``rel = exp(-((|a| - g0) / (sigma g0))^2 / 2)``,
``g_lp <- normalize((1 - alpha rel) pred + alpha rel normalize(a)) g0``. ``g_lp`` is the low-passed specific
force in the IMU frame: physically *up* at rest. A frame takes the sample nearest its time (ties: the
earlier one); the time is ``t_cam + timeshift_cam_imu`` unless ``level.use_timeshift`` is off.

Window method (``level.method`` "window"; offline, the whole bag is known): the gyroscope is
integrated once over the stream, ``R_k = R_{k-1} Exp(omega_k min(dt, 0.1))`` (IMU frame at sample k -> a
drifting reference frame W), the specific force is rotated into W, ``f_W,k = R_k a_k``, and a frame's
``g_lp`` is the Gaussian-weighted mean of ``f_W`` over ``t_i ± 3 window_sigma_s`` (weights
``exp(-((t_k - t_i) / sigma)^2 / 2)``, clipped to the stream) brought back to the IMU frame at the frame,
``R_i^T mean``. Why: in W gravity is constant while the linear acceleration integrates to a velocity change,
which is bounded for a person walking, so its window mean is ~ dv / (g T) (a turn that fools a 2 s filter
for its whole duration averages out); the window is symmetric, so a constant gyroscope bias's drift cancels
to first order; no accelerometer gate is needed (the walking bob averages out). Measured in docs/bags.md.

Smoother method (``level.method`` "smoother", the default; offline): a batch smoother of attitude and gyro bias,
:mod:`rigor.method.level_smoother`. Velocity method (``level.method`` "velocity"; offline): the
same with velocity states, the accelerometer bias and a walking-speed prior, :mod:`rigor.method.level_velocity`.

Levelling rotation (our convention, y down): with ``up = normalize(R_cam0_imu g_lp)`` in cam0 coordinates,
``y = -up``, ``z = normalize(e_z - (e_z . y) y)`` (cam0's optical axis made horizontal; e_x if degenerate),
``x = y × z``; ``R_cam0_P = [x | y | z]`` and ``R_P_cam0 = R_cam0_P^T``. This is the reference's
``L = [r | d | f]`` times ``diag(-1, -1, 1)``: its rotate180 step folded into the rotation. A non-finite
result reuses the previous frame's rotation.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

from rigor.config.capture_in import LevelConfig
from rigor.core.rig import ImuNoise
from rigor.geometry.equirect import equirect_dirs
from rigor.geometry.so3 import so3_exp_batch
from rigor.method.level_smoother import smoother_gravity
from rigor.method.level_velocity import velocity_gravity

VERSION = "6"  # 6: method velocity the default, its walking speed a random walk; 5: the smoother's gyro bias walk 5x
CONFIG_SECTIONS = ("level",)
MAX_GYRO_DT_S = 0.1


def _rodrigues_apply(w: tuple[float, float, float], v: tuple[float, float, float]) -> tuple[float, float, float]:
    """Exp(w) v for a rotation vector w (plain floats: this runs once per IMU sample)."""
    th = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if th < 1e-12:
        return v
    k = (w[0] / th, w[1] / th, w[2] / th)
    c, s = math.cos(th), math.sin(th)
    kv = k[0] * v[0] + k[1] * v[1] + k[2] * v[2]
    cx = (k[1] * v[2] - k[2] * v[1], k[2] * v[0] - k[0] * v[2], k[0] * v[1] - k[1] * v[0])
    return tuple(v[i] * c + cx[i] * s + k[i] * kv * (1 - c) for i in range(3))


def _unit(v) -> tuple[float, float, float]:
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / n, v[1] / n, v[2] / n) if n > 0 else (float("nan"),) * 3


def complementary_gravity(t_s: np.ndarray, accel: np.ndarray, gyro: np.ndarray, sample_idx: np.ndarray,
                          cfg: LevelConfig) -> np.ndarray:
    """``g_lp`` (Q, 3) float64 (IMU frame, m/s^2, points up at rest) after the IMU samples ``sample_idx``
    (Q,) of the stream ``t_s`` (M,) s, ``accel`` (M, 3) m/s^2, ``gyro`` (M, 3) rad/s (module docstring)."""
    want = np.asarray(sample_idx, dtype=np.int64)
    out = np.full((len(want), 3), np.nan)
    order = np.argsort(want, kind="stable")
    if len(want) == 0:
        return out
    t = np.asarray(t_s, dtype=np.float64).tolist()
    a_all = np.asarray(accel, dtype=np.float64).tolist()
    w_all = np.asarray(gyro, dtype=np.float64).tolist()
    g0 = math.sqrt(sum(x * x for x in a_all[0]))
    g = tuple(a_all[0])
    sig = cfg.accel_gate_sigma * g0
    j = 0
    last = int(want[order[-1]])
    for k in range(last + 1):
        if k:
            dt = max(t[k] - t[k - 1], 1e-6)
            alpha = 1.0 - math.exp(-dt / cfg.tau_s)
            h = min(dt, MAX_GYRO_DT_S)
            w = w_all[k]
            pred = _rodrigues_apply((-w[0] * h, -w[1] * h, -w[2] * h), _unit(g))
            a = a_all[k]
            na = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
            rel = math.exp(-0.5 * ((na - g0) / sig) ** 2) if sig > 0 else 0.0
            an = _unit(a)
            b = alpha * rel
            g = tuple(x * g0 for x in _unit(tuple((1 - b) * pred[i] + b * an[i] for i in range(3))))
        while j < len(order) and want[order[j]] == k:
            out[order[j]] = g
            j += 1
    return out


def integrate_gyro(t_s: np.ndarray, gyro: np.ndarray) -> np.ndarray:
    """``R_W_imu`` (M, 3, 3) float64: the gyro (M, 3) rad/s integrated over ``t_s`` (M,) s from the identity
    at the first sample (body-frame rates, right-multiplied; steps capped at ``MAX_GYRO_DT_S``)."""
    t = np.asarray(t_s, dtype=np.float64)
    h = np.minimum(np.diff(t, prepend=t[0]), MAX_GYRO_DT_S)
    w = np.asarray(gyro, dtype=np.float64) * h[:, None]
    inc = so3_exp_batch(w)
    out = np.empty_like(inc)
    cur = np.eye(3)
    for k in range(len(inc)):
        cur = cur @ inc[k]
        out[k] = cur
    return out


def window_gravity(t_s: np.ndarray, accel: np.ndarray, gyro: np.ndarray, sample_idx: np.ndarray,
                   cfg: LevelConfig) -> np.ndarray:
    """``g_lp`` (Q, 3) float64 (IMU frame, m/s^2, up) at the IMU samples ``sample_idx`` (Q,) by the window
    method (module docstring); inputs as :func:`complementary_gravity`."""
    t = np.asarray(t_s, dtype=np.float64)
    R = integrate_gyro(t, gyro)
    f_W = np.einsum("nij,nj->ni", R, np.asarray(accel, dtype=np.float64))
    sig = cfg.window_sigma_s
    out = np.empty((len(sample_idx), 3))
    for q, i in enumerate(np.asarray(sample_idx, dtype=np.int64)):
        lo, hi = np.searchsorted(t, [t[i] - 3 * sig, t[i] + 3 * sig], side="left")
        wt = np.exp(-0.5 * ((t[lo:hi] - t[i]) / sig) ** 2)
        out[q] = R[i].T @ (wt @ f_W[lo:hi]) / wt.sum()
    return out


def gravity_at(t_s: np.ndarray, accel: np.ndarray, gyro: np.ndarray, sample_idx: np.ndarray,
               cfg: LevelConfig, noise: ImuNoise | None = None) -> np.ndarray:
    """``g_lp`` (Q, 3) by ``cfg.method`` ("velocity", "window", "smoother" or "complementary"; module
    docstring); ``noise`` (the calibration's IMU noise) is used by the two smoothers."""
    if cfg.method == "velocity":
        return velocity_gravity(t_s, accel, gyro, sample_idx, cfg, noise)
    if cfg.method == "smoother":
        return smoother_gravity(t_s, accel, gyro, sample_idx, cfg, noise)
    fn = window_gravity if cfg.method == "window" else complementary_gravity
    return fn(t_s, accel, gyro, sample_idx, cfg)


def nearest_sample(t_s: np.ndarray, query_s: np.ndarray) -> np.ndarray:
    """Index (Q,) of the sample of ``t_s`` (M,, increasing) nearest each query time; ties go earlier."""
    t = np.asarray(t_s, dtype=np.float64)
    q = np.asarray(query_s, dtype=np.float64)
    hi = np.clip(np.searchsorted(t, q, side="left"), 1, len(t) - 1)
    lo = hi - 1
    return np.where(np.abs(t[hi] - q) < np.abs(q - t[lo]), hi, lo)


def levelling_rotation(up_cam0: np.ndarray) -> np.ndarray:
    """``R_P_cam0`` (3, 3) float64 from the up direction in cam0 coordinates (module docstring); NaN if
    ``up_cam0`` is not finite."""
    y = -np.asarray(up_cam0, dtype=np.float64)
    y = y / np.linalg.norm(y)
    ez = np.array([0.0, 0.0, 1.0])
    z = ez - (ez @ y) * y
    if not np.linalg.norm(z) > 1e-6:
        ex = np.array([1.0, 0.0, 0.0])
        z = ex - (ex @ y) * y
    z = z / np.linalg.norm(z)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=1).T


def level_rotations(g_imu: np.ndarray, R_cam0_imu: np.ndarray) -> np.ndarray:
    """``R_P_cam0`` (Q, 3, 3) per frame from ``g_lp`` (Q, 3) in the IMU frame; a non-finite frame reuses the
    previous rotation (the first finite one for leading frames; identity if none is finite)."""
    out = np.empty((len(g_imu), 3, 3))
    prev = None
    for i, g in enumerate(np.asarray(g_imu, dtype=np.float64)):
        R = levelling_rotation(R_cam0_imu @ g) if np.all(np.isfinite(g)) else None
        if R is None or not np.all(np.isfinite(R)):
            R = prev
        out[i] = np.nan if R is None else R
        prev = R
    finite = [i for i in range(len(out)) if np.all(np.isfinite(out[i]))]
    fill = out[finite[0]] if finite else np.eye(3)
    for i in range(len(out)):
        if not np.all(np.isfinite(out[i])):
            out[i] = fill
    return out


def rotate_equirect(img: np.ndarray, R_src_dst: np.ndarray) -> np.ndarray:
    """Resample an equirect (H, W, ...) from frame src into frame dst: pixel direction d_dst is looked up at
    ``R_src_dst d_dst`` (bilinear, longitude wrapped, rows clamped at the poles). Returns the same shape and
    dtype. The map changes with every rotation, so it is computed here, in float32 and in place (the
    per-frame cost of levelling)."""
    H, W = img.shape[:2]
    X, Y, Z = _dirs32(W, H)
    R = np.asarray(R_src_dst, dtype=np.float32)
    x, y, z = (np.multiply(X, R[k, 0]) for k in range(3))
    for row, out in enumerate((x, y, z)):
        out += Y * R[row, 1]
        out += Z * R[row, 2]
    mx = np.arctan2(x, z, out=x)
    mx += np.float32(np.pi)
    mx *= np.float32(W / (2 * np.pi))
    mx -= np.float32(0.5)
    np.clip(y, -1.0, 1.0, out=y)
    my = np.arcsin(y, out=y)
    my += np.float32(np.pi / 2)
    my *= np.float32(H / np.pi)
    my -= np.float32(0.5)
    np.clip(my, 0, H - 1, out=my)
    return cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)


_DIRS: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


def _dirs32(width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The panorama frame's pixel directions as three contiguous (H, W) float32 arrays (cached, one size)."""
    if (width, height) not in _DIRS:
        _DIRS.clear()
        d = equirect_dirs(width, height).astype(np.float32)
        _DIRS[(width, height)] = tuple(np.ascontiguousarray(d[..., k]) for k in range(3))
    return _DIRS[(width, height)]
