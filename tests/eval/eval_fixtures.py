"""Small synthetic ground truth for the evaluation tests: a walk and a box room with pillars.

(A uniquely named module, not conftest.py, so that importing it never clashes with tests/conftest.py.)"""
from __future__ import annotations

import numpy as np

from rigor.geometry.poses import pose_from_rt
from rigor.geometry.so3 import rot_z
from rigor.io.tum import Trajectory


def make_walk(n: int = 300, rate_hz: float = 3.0, t0: float = 10000.0) -> Trajectory:
    """A non-planar loop-ish walk (m) at ``rate_hz``; orientation = heading yaw."""
    t = t0 + np.arange(n) / rate_hz
    u = np.linspace(0, 2 * np.pi, n)
    p = np.stack([8 * np.cos(u) + 2 * np.cos(3 * u), 5 * np.sin(u), 1.2 + 0.3 * np.sin(2 * u)], axis=1)
    yaw = np.arctan2(np.gradient(p[:, 1]), np.gradient(p[:, 0]))
    return Trajectory(t, pose_from_rt(np.stack([rot_z(a) for a in yaw]), p))


def make_room(spacing: float = 0.1, seed: int | None = None) -> np.ndarray:
    """Points (N, 3) on floor (z=0), ceiling (z=3), walls of a 10 x 6 m room at (2..12, 1..7) and two
    pillars; asymmetric so that registration is well posed. A regular grid, or (``seed`` given) uniform random
    samples of the same density, like a LiDAR / a reconstruction (point-to-point ICP stalls on grids)."""
    rng = None if seed is None else np.random.default_rng(seed)

    def grid(a0, a1, b0, b1):
        if rng is not None:
            n = int((a1 - a0) * (b1 - b0) / spacing ** 2)
            return rng.uniform(a0, a1, n), rng.uniform(b0, b1, n)
        a, b = np.meshgrid(np.arange(a0, a1 + 1e-9, spacing), np.arange(b0, b1 + 1e-9, spacing), indexing="ij")
        return a.ravel(), b.ravel()
    parts = []
    x, y = grid(2, 12, 1, 7)
    parts += [np.stack([x, y, np.zeros_like(x)], 1), np.stack([x, y, np.full_like(x, 3.0)], 1)]
    x, z = grid(2, 12, 0, 3)
    parts += [np.stack([x, np.full_like(x, 1.0), z], 1), np.stack([x, np.full_like(x, 7.0), z], 1)]
    y, z = grid(1, 7, 0, 3)
    parts += [np.stack([np.full_like(y, 2.0), y, z], 1), np.stack([np.full_like(y, 12.0), y, z], 1)]
    for cx, cy, r in ((5.0, 3.0, 0.3), (9.5, 5.2, 0.5)):
        ang, z = grid(0, 2 * np.pi, 0, 3)
        parts.append(np.stack([cx + r * np.cos(ang), cy + r * np.sin(ang), z], 1))
    return np.concatenate(parts)
