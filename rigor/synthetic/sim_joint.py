"""Joint predictions of several runs of views (loop verification): runs, GT overlap, run placement.

A joint call holds contiguous runs of global view ids (e.g. 20 + 20 views far apart in time). When a later
run sees the first run's surfaces (GT points overlap), it keeps its true placement up to a small joint
error; when it does not (a false loop), the simulator must not reveal the truth, so the run is superimposed
on the first run's place with a random offset and a yaw near a multiple of 90° (how look-alike structure
fools a network), scaled, and later given extra rig breaks. Poses here are world ``T_world_cam`` (n, 4, 4),
z-up world.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from rigor.config.simulator import SimulatorConfig
from rigor.geometry.camera import backproject_depth
from rigor.geometry.so3 import so3_exp
from rigor.geometry.views import N_VIEWS
from rigor.synthetic.sim_errors import heading_rad, rot_about

WORLD_UP = np.array([0.0, 0.0, 1.0])
_OVERLAP_STRIDE_PX = 6
_OVERLAP_MAX_POINTS = 6000


def split_runs(ids: list[int]) -> list[slice]:
    """Slices of ``ids`` over maximal runs of consecutive global view ids (id[i+1] = id[i] + 1)."""
    cuts = [0] + [i for i in range(1, len(ids)) if ids[i] != ids[i - 1] + 1] + [len(ids)]
    return [slice(a, b) for a, b in zip(cuts[:-1], cuts[1:])]


def gt_points(depth: np.ndarray, K: np.ndarray, T_world_cam: np.ndarray) -> np.ndarray:
    """Sub-sampled world points (M, 3) of a run: depth (n, h, w) metres, K (3, 3), poses (n, 4, 4)."""
    s = _OVERLAP_STRIDE_PX
    Ks = K.copy()
    Ks[:2] /= s  # pixel (i s, j s) of the full map is pixel (i, j) of the strided map: K scales by 1/s
    pts = [backproject_depth(d[::s, ::s], Ks, T).reshape(-1, 3) for d, T in zip(depth, T_world_cam)]
    pts = np.concatenate(pts)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) > _OVERLAP_MAX_POINTS:  # evenly spaced, deterministic
        pts = pts[np.linspace(0, len(pts) - 1, _OVERLAP_MAX_POINTS).astype(np.int64)]
    return pts


def overlap_fraction(points_a: np.ndarray, points_b: np.ndarray, distance_m: float) -> float:
    """Fraction of ``points_b`` with a point of ``points_a`` within ``distance_m`` (0 if either is empty)."""
    if len(points_a) == 0 or len(points_b) == 0:
        return 0.0
    d, _ = cKDTree(points_a).query(points_b, k=1, distance_upper_bound=distance_m)
    return float(np.mean(np.isfinite(d)))


def place_run(T: np.ndarray, R: np.ndarray, target: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """Move a run's poses (n, 4, 4) by the similarity that takes its first centre to ``target``:
    ``X -> target + scale R (X - c0)``; rotations become ``R R_cam`` (poses stay rigid)."""
    c0 = T[0, :3, 3]
    out = T.copy()
    out[:, :3, :3] = R @ T[:, :3, :3]
    out[:, :3, 3] = target + scale * (T[:, :3, 3] - c0) @ R.T
    return out


def true_joint_error(T: np.ndarray, cfg: SimulatorConfig, rng: np.random.Generator) -> np.ndarray:
    """A true loop: the run keeps its GT placement up to a small rigid joint error (m, deg per axis)."""
    R = so3_exp(rng.normal(0.0, np.radians(cfg.joint_rot_sigma_deg), 3))
    return place_run(T, R, T[0, :3, 3] + rng.normal(0.0, cfg.joint_center_sigma_m, 3))


def hallucinate(T_first: np.ndarray, views_first: np.ndarray, T: np.ndarray, views: np.ndarray,
                cfg: SimulatorConfig, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """A false loop: superimpose the run on the first run's middle view position, offset horizontally by
    up to ``false_loop_offset_max_m``, yawed to the first run's heading + 90° q + noise, scaled by
    exp(N(0, false_loop_scale_sigma_log)). Returns (poses (n, 4, 4), scale)."""
    mid = len(T_first) // 2
    r = cfg.false_loop_offset_max_m * np.sqrt(rng.random())
    phi = rng.uniform(0.0, 2.0 * np.pi)
    target = T_first[mid, :3, 3] + r * np.array([np.cos(phi), np.sin(phi), 0.0])
    target[2] = T[0, 2, 3]  # keep the run's own height: a network keeps gravity and eye height
    q = int(rng.integers(0, N_VIEWS))
    yaw = (heading_rad(T_first[mid, :3, :3], int(views_first[mid]), WORLD_UP)
           - heading_rad(T[0, :3, :3], int(views[0]), WORLD_UP)
           + q * np.pi / 2 + np.radians(rng.normal(0.0, cfg.false_loop_yaw_noise_deg)))
    scale = float(np.exp(rng.normal(0.0, cfg.false_loop_scale_sigma_log)))
    return place_run(T, rot_about(WORLD_UP, yaw), target, scale), scale
