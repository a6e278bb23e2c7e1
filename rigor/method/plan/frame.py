"""From the estimate's world frame to the plan (map) frame: gravity, the initial alignment, the wall slice.

Map frame = plan frame: the plan's bottom-left pixel is (0, 0), x right, y up (plan rows from the bottom),
z up, metres. ``T_map_world`` (4, 4) float64 maps estimate-world points into the map; it is rigid (the
estimate of a metric predictor is metric). Panorama frames are y-down (docs/conventions.md).
"""
from __future__ import annotations

import numpy as np

from rigor.config.localize import LocalizeConfig
from rigor.geometry.poses import pose_from_rt
from rigor.geometry.so3 import rot_z, so3_exp


def world_up(R_world_pano: np.ndarray) -> np.ndarray:
    """Up (3,) in the estimate's world: minus the mean of the panoramas' y (down) axes, (P, 3, 3) input."""
    down = np.asarray(R_world_pano)[:, :, 1].mean(axis=0)
    return -down / np.linalg.norm(down)


def level_rotation(up: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking unit ``up`` (3,) to +z."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(up, z)
    s, c = np.linalg.norm(axis), float(np.dot(up, z))
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    return so3_exp(axis / s * np.arctan2(s, c))


def yaw_of(R: np.ndarray) -> float:
    """Heading (rad) of the rotation about +z nearest to ``R`` (3, 3) in its x-y block."""
    return float(np.arctan2(R[1, 0] - R[0, 1], R[0, 0] + R[1, 1]))


def initial_map_from_world(T_world_body0: np.ndarray, T_map_body0: np.ndarray, up_world: np.ndarray) -> np.ndarray:
    """``T_map_world`` (4, 4): the world levelled (``up_world`` -> map z), turned about z so that the body's
    heading at the initial time matches the given pose's, and moved so that its position does."""
    L = level_rotation(up_world)
    M = T_map_body0[:3, :3] @ (L @ T_world_body0[:3, :3]).T
    R = rot_z(yaw_of(M)) @ L
    return pose_from_rt(R, T_map_body0[:3, 3] - R @ T_world_body0[:3, 3])


def correction(theta_rad: float, t_m: tuple[float, float], pivot: np.ndarray) -> np.ndarray:
    """A 2D placement ``p -> R(theta) (p - pivot) + pivot + t`` as a map-frame pose (4, 4) (about z)."""
    R = rot_z(theta_rad)
    p = np.array([pivot[0], pivot[1], 0.0])
    return pose_from_rt(R, p - R @ p + np.array([t_m[0], t_m[1], 0.0]))


def floor_below(z_rel: np.ndarray, cfg: LocalizeConfig) -> float | None:
    """The floor's height (m, relative to the cameras) in heights ``z_rel`` (N,) relative to the cameras: the
    fullest 5 cm bin between 2.5 m and 0.3 m below them, when it holds at least ``cfg.floor_peak_ratio`` times
    the median non-empty bin (a floor is one dense plane; walls alone spread evenly); None without such a peak."""
    if cfg.band_floor_clearance_m <= 0:
        return None
    counts, edges = np.histogram(z_rel, bins=44, range=(-2.5, -0.3))
    i = int(np.argmax(counts))
    if counts[i] < 20 or counts[i] < cfg.floor_peak_ratio * float(np.median(counts[counts > 0])):
        return None
    return float(0.5 * (edges[i] + edges[i + 1]))


def wall_slice(points_map: np.ndarray, camera_z_m: float | np.ndarray, cfg: LocalizeConfig,
               seed: int = 0) -> np.ndarray:
    """The wall band of a map-frame cloud (N, 3) as 2D points (M, 2): heights within ``cfg.band_*`` of the
    camera height ``camera_z_m`` (a float, or (N,) per point: the height of each point's nearest camera, so a
    walk whose height drifts is cut at the same height above its floor everywhere) and at least
    ``cfg.band_floor_clearance_m`` above the floor found below them (``floor_below``), one point per
    ``cfg.slice_cell_m`` cell, at most ``cfg.max_points`` (seeded)."""
    p = np.asarray(points_map, dtype=np.float64)
    z = p[:, 2] - camera_z_m
    lo = -cfg.band_below_camera_m
    floor = floor_below(z, cfg)
    if floor is not None:
        lo = max(lo, floor + cfg.band_floor_clearance_m)
    keep = (z >= lo) & (z <= cfg.band_above_camera_m)
    xy = p[keep, :2]
    if len(xy) == 0:
        return xy
    _, first = np.unique(np.floor(xy / cfg.slice_cell_m).astype(np.int64), axis=0, return_index=True)
    xy = xy[np.sort(first)]
    if len(xy) > cfg.max_points:
        xy = xy[np.sort(np.random.default_rng(seed).choice(len(xy), cfg.max_points, replace=False))]
    return xy
