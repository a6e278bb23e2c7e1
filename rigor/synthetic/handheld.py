"""A handheld rig along a walk, and the IMU it would measure (the synthetic bag's motion).

The walk (``rigor.synthetic.trajectories.Walk``, gravity-aligned ``T_world_pano`` samples) is made
continuous: centre by a cubic spline, heading by a cubic spline of the unwrapped heading. On top of it, a
person's hand: pitch (about the rig's x) and roll (about its z) from three slow sinusoids each (periods 5 to
17 s, seeded phases) scaled to ``tilt_max_deg``, and a walking bob at ``step_hz`` (2 cm up and down, 1° of
roll sway at half the step rate, 0.5° of pitch). The rig's stitch frame S (x right, y down, z forward) is
``R_world_S = R_world_pano(heading) R_x(pitch) R_z(roll)``; cam0 is mounted upside down:
``R_world_cam0 = R_world_S R_S_cam0`` with ``R_S_cam0 = diag(-1, -1, 1)``; cam0's centre is the walk's.

IMU (Kalibr noise model): specific force ``f = R_world_imu^T (a_world - g)`` (g = (0, 0, -9.81) m/s^2, so
``f`` points up at rest) and body angular rate, both by central differences of the continuous pose, plus
white noise ``density sqrt(rate)`` and biases that random-walk with ``random_walk sqrt(dt)`` per sample.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from rigor.core.rig import ImuNoise
from rigor.geometry.so3 import so3_log
from rigor.geometry.views import pano_rotation_from_heading
from rigor.synthetic.trajectories import Walk

GRAVITY_MPS2 = 9.81
R_S_CAM0 = np.diag([-1.0, -1.0, 1.0])
_DIFF_S = 1e-3


def _rx(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def _rz(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


@dataclass(frozen=True)
class HandheldMotion:
    """Continuous ``T_world_cam0(t)`` along ``walk`` with a seeded hand (module docstring)."""

    walk: Walk
    tilt_max_deg: float = 15.0
    step_hz: float = 1.8
    seed: int = 0

    def __post_init__(self) -> None:
        t = self.walk.timestamps_s
        fwd = self.walk.T_world_pano[:, :3, 2]
        heading = np.unwrap(np.arctan2(fwd[:, 1], fwd[:, 0]))
        object.__setattr__(self, "_pos", CubicSpline(t, self.walk.T_world_pano[:, :3, 3], bc_type="natural"))
        object.__setattr__(self, "_heading", CubicSpline(t, heading, bc_type="natural"))
        rng = np.random.default_rng([self.seed, 11])
        periods = rng.uniform(5.0, 17.0, size=(2, 3))
        phases = rng.uniform(0, 2 * np.pi, size=(2, 3))
        object.__setattr__(self, "_tilt", (periods, phases))

    @property
    def span_s(self) -> tuple[float, float]:
        return float(self.walk.timestamps_s[0]), float(self.walk.timestamps_s[-1])

    def _angles(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        periods, phases = self._tilt
        amp = np.radians(self.tilt_max_deg) / 3.0
        slow = [sum(amp * np.sin(2 * np.pi * t / periods[a, k] + phases[a, k]) for k in range(3)) for a in (0, 1)]
        step = 2 * np.pi * self.step_hz * t
        pitch = slow[0] + np.radians(0.5) * np.sin(step)
        roll = slow[1] + np.radians(1.0) * np.sin(step / 2)
        return pitch, roll

    def T_world_cam0(self, t_s: np.ndarray) -> np.ndarray:
        """(N, 4, 4) float64 camera-to-world poses of cam0 at times ``t_s`` (N,) (clamped to the walk)."""
        t = np.clip(np.asarray(t_s, dtype=np.float64), *self.span_s)
        pitch, roll = self._angles(np.asarray(t_s, dtype=np.float64))
        R_world_pano = np.stack([pano_rotation_from_heading(h) for h in self._heading(t)])
        R = R_world_pano @ _rx(pitch) @ _rz(roll) @ R_S_CAM0
        out = np.tile(np.eye(4), (len(t), 1, 1))
        out[:, :3, :3] = R
        out[:, :3, 3] = self._pos(t)
        out[:, 2, 3] += 0.02 * np.sin(2 * np.pi * self.step_hz * np.asarray(t_s, dtype=np.float64))
        return out


def synthesize_imu(motion: HandheldMotion, T_cam0_imu: np.ndarray, t_s: np.ndarray, noise: ImuNoise | None,
                   seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(accel (N, 3) m/s^2, gyro (N, 3) rad/s)`` in the IMU frame at times ``t_s`` (N,) (module docstring);
    ``noise`` None = exact."""
    t = np.asarray(t_s, dtype=np.float64)
    T_c_i = np.asarray(T_cam0_imu, dtype=np.float64)

    def T_world_imu(tt):
        return motion.T_world_cam0(tt) @ T_c_i

    h = _DIFF_S
    Tm, T0, Tp = T_world_imu(t - h), T_world_imu(t), T_world_imu(t + h)
    acc_w = (Tp[:, :3, 3] - 2 * T0[:, :3, 3] + Tm[:, :3, 3]) / (h * h)
    R0 = T0[:, :3, :3]
    f = np.einsum("nji,nj->ni", R0, acc_w - np.array([0.0, 0.0, -GRAVITY_MPS2]))
    rel = np.swapaxes(Tm[:, :3, :3], 1, 2) @ Tp[:, :3, :3]
    gyro = np.stack([so3_log(r) for r in rel]) / (2 * h)
    if noise is None:
        return f, gyro
    rng = np.random.default_rng([seed, 17])
    dt = np.diff(t, prepend=t[0] - 1.0 / noise.update_rate_hz)
    rate = 1.0 / np.median(dt)
    acc_b = np.cumsum(rng.normal(size=f.shape) * noise.accelerometer_random_walk * np.sqrt(dt)[:, None], axis=0)
    gyr_b = np.cumsum(rng.normal(size=f.shape) * noise.gyroscope_random_walk * np.sqrt(dt)[:, None], axis=0)
    f = f + acc_b + rng.normal(size=f.shape) * noise.accelerometer_noise_density * np.sqrt(rate)
    gyro = gyro + gyr_b + rng.normal(size=f.shape) * noise.gyroscope_noise_density * np.sqrt(rate)
    return f, gyro
