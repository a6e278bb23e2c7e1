"""The two plan fits of the ``localize`` stage: the global one (the whole walk: initial alignment, then the
registration of its wall slice) and the local one per block (the constraints of ``graph.floorplan_factors``)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from rigor.config.localize import LocalizeConfig
from rigor.core.records import JsonRecord
from rigor.geometry.interpolate import interpolate_poses
from rigor.geometry.sim3 import Sim3
from rigor.method.graph_plan import PlanConstraint
from rigor.method.plan.field import PlanField, plan_field
from rigor.method.plan.frame import correction, initial_map_from_world, wall_slice, world_up
from rigor.method.plan.register import Placement, PlanFitError, coarse_candidates, coarse_volume, refine, \
    register_slice

# Stage declaration (rigor/pipeline/stage_keys.py): bump VERSION when the output changes.
VERSION = "2"
CONFIG_SECTIONS = ("localize",)


@dataclass(frozen=True)
class GlobalFit:
    """``T_map_world_init`` / ``T_map_world`` (4, 4): the initial alignment and the registered one;
    ``best`` and the distinct ``answers`` of the registration (about ``pivot`` (2,), map metres), the slice's
    ``n_points``, the median camera height ``camera_z_m`` (map) and the ``slice_xy`` (M, 2) as registered."""

    T_map_world_init: np.ndarray
    T_map_world: np.ndarray
    best: Placement
    answers: list[Placement]
    pivot: np.ndarray
    n_points: int
    camera_z_m: float
    slice_xy: np.ndarray


def fields(walls: np.ndarray, resolution_m: float, xy: np.ndarray, margin_m: float,
           cfg: LocalizeConfig) -> tuple[PlanField, PlanField]:
    """Coarse and fine fields over the box of ``xy`` (N, 2) grown by ``margin_m``."""
    lo, hi = xy.min(0) - margin_m, xy.max(0) + margin_m
    return (plan_field(walls, resolution_m, lo, hi, cfg.coarse_cell_m, cfg.coarse_truncate_m),
            plan_field(walls, resolution_m, lo, hi, cfg.fine_cell_m, cfg.fine_truncate_m))


def _transform(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ T[:3, :3].T + T[:3, 3]


def registration_window(cloud: np.ndarray, times_s: np.ndarray, centres: np.ndarray, t0_s: float,
                        window_s: float | None) -> np.ndarray:
    """The points of ``cloud`` (M, 3) whose nearest camera centre (``centres`` (N, 3) at ``times_s``) lies
    within ``window_s`` of ``t0_s`` (a long walk's drift elsewhere would blur its walls); all with None."""
    near = np.abs(np.asarray(times_s, dtype=np.float64) - t0_s) <= (np.inf if window_s is None else window_s)
    if near.all() or not near.any():
        return cloud
    _, nearest = cKDTree(centres).query(cloud, workers=1)
    return cloud[near[nearest]]


def global_fit(walls: np.ndarray, resolution_m: float, times_s: np.ndarray, T_world_body: np.ndarray,
               cloud_world: np.ndarray, init_time_s: float, T_map_body0: np.ndarray,
               cfg: LocalizeConfig) -> GlobalFit:
    """Level the walk, align it to the given pose at ``init_time_s`` (the estimate's pose there
    interpolated) and register the wall slice of its part near that time (``registration_window``) to the
    plan (``register_slice``; raises PlanFitError)."""
    T0, ok = interpolate_poses(times_s, T_world_body, np.array([init_time_s]),
                               max_extrapolation_s=cfg.frames_max_extrapolation_s)
    if not ok[0]:
        raise PlanFitError(f"the initial pose's time {init_time_s:.3f} s is outside the walk "
                           f"[{times_s[0]:.3f}, {times_s[-1]:.3f}] s; give a pose inside it")
    T_init = initial_map_from_world(T0[0], T_map_body0, world_up(T_world_body[:, :3, :3]))
    cam_z = float(np.median(_transform(T_init, T_world_body[:, :3, 3])[:, 2]))
    near = registration_window(np.asarray(cloud_world, dtype=np.float64), times_s, T_world_body[:, :3, 3],
                               init_time_s, cfg.register_window_s)
    xy = wall_slice(_transform(T_init, near), cam_z, cfg)
    if len(xy) < 50:
        raise PlanFitError(f"only {len(xy)} cloud points lie in the wall band around the camera height; "
                           "check localize.band_*_camera_m and the reconstruction")
    coarse, fine = fields(walls, resolution_m, xy, cfg.search_radius_m + 1.0, cfg)
    pivot = T_map_body0[:2, 3].copy()
    best, answers = register_slice(coarse, fine, xy, pivot, 0.0, cfg)
    C = correction(best.theta_rad, best.t_m, pivot)
    return GlobalFit(T_init, C @ T_init, best, answers, pivot, len(xy), cam_z, _transform(C, np.c_[xy, 0 * xy[:, 0]])[:, :2])


@dataclass(frozen=True)
class BlockFit(JsonRecord):
    """One block's local fit: ``constraint`` (None = no factor, ``reason`` says why) and the placement."""

    block: int
    constraint: PlanConstraint | None
    placement: Placement | None
    n_points: int
    reason: str


def block_fit(field_c: PlanField, field_f: PlanField, T_map_world: np.ndarray, G: Sim3, points_block: np.ndarray,
              block: int, camera_z_m: float, cfg: LocalizeConfig) -> BlockFit:
    """Register block ``block``'s own slice (its points (N, 3) block frame, moved by ``G`` and ``T_map_world``)
    within ``cfg.block_search_*``; a good fit gives an absolute (x, y, yaw) constraint with its covariance."""
    S = Sim3(1.0, T_map_world[:3, :3], T_map_world[:3, 3]) @ G
    xy = wall_slice(S.apply(np.asarray(points_block, dtype=np.float64)), camera_z_m, cfg, seed=block)
    if len(xy) < cfg.block_min_points:
        return BlockFit(block, None, None, len(xy), f"{len(xy)} slice points < {cfg.block_min_points}")
    pivot = xy.mean(0)
    step = np.radians(cfg.yaw_step_deg)
    half = np.radians(cfg.block_search_yaw_deg)
    yaws = np.arange(-half, half + step / 2, step)
    vol, offs = coarse_volume(field_c, xy, pivot, yaws, cfg.block_search_m)
    th, t = coarse_candidates(vol, yaws, offs, pivot, pivot, cfg)[0]
    fit = refine(field_f, xy, pivot, th, t, cfg, effective_points=cfg.block_effective_points)
    if fit.inliers < cfg.block_min_inlier_fraction:
        return BlockFit(block, None, fit, len(xy), f"inlier fraction {fit.inliers:.2f} < {cfg.block_min_inlier_fraction}")
    if np.hypot(*fit.t_m) > cfg.block_search_m * 1.5:
        return BlockFit(block, None, fit, len(xy), "the fit left the search window")
    cov = np.asarray(fit.cov) + np.diag([cfg.block_sigma_floor_m ** 2] * 2 + [np.radians(cfg.block_sigma_floor_deg) ** 2])
    S_inv = S.inverse()
    centre = S_inv.apply(np.array([[pivot[0], pivot[1], camera_z_m]]))[0]
    heading = S.R.T @ np.array([1.0, 0.0, 0.0])
    c = PlanConstraint(block, tuple(map(float, centre)), tuple(map(float, heading)),
                       (float(pivot[0] + fit.t_m[0]), float(pivot[1] + fit.t_m[1])), float(fit.theta_rad),
                       tuple(map(tuple, np.linalg.inv(cov))))
    return BlockFit(block, c, fit, len(xy), "used")
