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
VERSION = "3"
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


def whole_plan_fields(walls: np.ndarray, resolution_m: float, cfg: LocalizeConfig) -> tuple[PlanField, PlanField]:
    """Coarse and fine fields over the whole plan (the block fits of a drifted walk may land anywhere in it)."""
    corners = np.array([[0.0, 0.0], [walls.shape[1] * resolution_m, walls.shape[0] * resolution_m]])
    return fields(walls, resolution_m, corners, 0.0, cfg)


def _transform(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    return p @ T[:3, :3].T + T[:3, 3]


def registration_window(times_s: np.ndarray, t0_s: float, window_s: float | None) -> np.ndarray:
    """(N,) bool: the panoramas (at ``times_s``) within ``window_s`` of ``t0_s``; all with None (or when none
    is: a window shorter than the panorama spacing keeps the whole walk)."""
    near = np.abs(np.asarray(times_s, dtype=np.float64) - t0_s) <= (np.inf if window_s is None else window_s)
    return near if near.any() else np.ones_like(near)


def global_fit(walls: np.ndarray, resolution_m: float, times_s: np.ndarray, T_world_body: np.ndarray,
               cloud_world: np.ndarray, init_time_s: float, T_map_body0: np.ndarray,
               cfg: LocalizeConfig) -> GlobalFit:
    """Level the walk, align it to the given pose at ``init_time_s`` (the estimate's pose there
    interpolated) and register the wall slice of the cloud points whose nearest panorama lies in the
    ``registration_window`` to the plan (``register_slice``; raises PlanFitError). Each point's band is
    taken about its nearest panorama's height: a long walk's height drifts."""
    T0, ok = interpolate_poses(times_s, T_world_body, np.array([init_time_s]),
                               max_extrapolation_s=cfg.frames_max_extrapolation_s)
    if not ok[0]:
        raise PlanFitError(f"the initial pose's time {init_time_s:.3f} s is outside the walk "
                           f"[{times_s[0]:.3f}, {times_s[-1]:.3f}] s; give a pose inside it")
    T_init = initial_map_from_world(T0[0], T_map_body0, world_up(T_world_body[:, :3, :3]))
    centres = _transform(T_init, T_world_body[:, :3, 3])
    near = registration_window(times_s, init_time_s, cfg.register_window_s)
    cloud = _transform(T_init, np.asarray(cloud_world, dtype=np.float64))
    nearest = cKDTree(centres).query(cloud, workers=1)[1]
    keep = near[nearest]
    xy = wall_slice(cloud[keep], centres[nearest[keep], 2], cfg)
    cam_z = float(np.median(centres[near, 2]))
    if len(xy) < 50:
        raise PlanFitError(f"only {len(xy)} cloud points lie in the wall band around the camera height; "
                           "check localize.band_*_camera_m and the reconstruction")
    coarse, fine = fields(walls, resolution_m, xy, cfg.search_radius_m + 1.0, cfg)
    pivot = T_map_body0[:2, 3].copy()
    best, answers = register_slice(coarse, fine, xy, pivot, 0.0, cfg)
    C = correction(best.theta_rad, best.t_m, pivot)
    return GlobalFit(T_init, C @ T_init, best, answers, pivot, len(xy), cam_z,
                     _transform(C, np.c_[xy, 0 * xy[:, 0]])[:, :2])


@dataclass(frozen=True)
class BlockFit(JsonRecord):
    """One block's local fit: ``constraint`` (None = no factor, ``reason`` says why), the placement and
    ``C_map`` (4x4 nested tuples): the map correction the fit found for the block (its placement after the
    ``prior`` it started from; the prior alone when unused), which a tracking neighbour starts from."""

    block: int
    constraint: PlanConstraint | None
    placement: Placement | None
    n_points: int
    reason: str
    C_map: tuple[tuple[float, ...], ...] | None = None


def block_fit(field_c: PlanField, field_f: PlanField, T_map_world: np.ndarray, G: Sim3, points_block: np.ndarray,
              block: int, centres_block: np.ndarray, cfg: LocalizeConfig, prior: np.ndarray | None = None,
              search: tuple[float, float] | None = None, relocate: bool = False) -> BlockFit:
    """Register block ``block``'s own slice (its points (N, 3) block frame, moved by ``G``, ``T_map_world`` and
    the map correction ``prior`` (4, 4), identity when None) within ``cfg.block_search_*``, cut about the median
    height of its cameras ``centres_block`` (V, 3) block frame; a good fit gives an absolute (x, y, yaw)
    constraint with its covariance. ``search`` = (metres, degrees) replaces ``cfg.block_search_*``; with
    ``relocate`` the block is searched like the global fit (``register_slice``, its refusals included) within
    ``cfg.block_relocate_*``."""
    search_m, search_deg = (cfg.block_search_m, cfg.block_search_yaw_deg) if search is None else search
    P = np.eye(4) if prior is None else np.asarray(prior, dtype=np.float64)
    T = P @ T_map_world
    S = Sim3(1.0, T[:3, :3], T[:3, 3]) @ G
    camera_z_m = float(np.median(S.apply(np.asarray(centres_block, dtype=np.float64))[:, 2]))
    xy = wall_slice(S.apply(np.asarray(points_block, dtype=np.float64)), camera_z_m, cfg, seed=block)
    keep = tuple(map(tuple, P))
    if len(xy) < cfg.block_min_points:
        return BlockFit(block, None, None, len(xy), f"{len(xy)} slice points < {cfg.block_min_points}", keep)
    pivot = xy.mean(0)
    if relocate:  # lost: the global fit's search and refusals (ambiguous, not fitting) in a wider window
        search_m, search_deg = cfg.block_relocate_m, cfg.block_relocate_yaw_deg
        try:
            best, _ = register_slice(field_c, field_f, xy, pivot, 0.0,
                                     cfg.model_copy(update={"search_radius_m": search_m, "search_yaw_deg": search_deg}))
        except PlanFitError as e:
            return BlockFit(block, None, None, len(xy), f"relocation refused: {str(e).split(':')[0]}", keep)
        th, t = best.theta_rad, np.asarray(best.t_m)
    else:
        step = np.radians(cfg.yaw_step_deg)
        half = np.radians(search_deg)
        yaws = np.arange(-half, half + step / 2, step)
        vol, offs = coarse_volume(field_c, xy, pivot, yaws, search_m)
        th, t = coarse_candidates(vol, yaws, offs, pivot, pivot, cfg)[0]
    fit = refine(field_f, xy, pivot, th, t, cfg, effective_points=cfg.block_effective_points)
    if fit.inliers < cfg.block_min_inlier_fraction:
        return BlockFit(block, None, fit, len(xy),
                        f"inlier fraction {fit.inliers:.2f} < {cfg.block_min_inlier_fraction}", keep)
    if np.hypot(*fit.t_m) > search_m * 1.5 or abs(np.degrees(fit.theta_rad)) > search_deg * 1.5:
        return BlockFit(block, None, fit, len(xy), "the fit left the search window", keep)
    floor = [cfg.block_sigma_floor_m ** 2] * 2 + [np.radians(cfg.block_sigma_floor_deg) ** 2]
    cov = np.asarray(fit.cov) + np.diag(floor)
    S_inv = S.inverse()
    centre = S_inv.apply(np.array([[pivot[0], pivot[1], camera_z_m]]))[0]
    heading = S.R.T @ np.array([1.0, 0.0, 0.0])
    c = PlanConstraint(block, tuple(map(float, centre)), tuple(map(float, heading)),
                       (float(pivot[0] + fit.t_m[0]), float(pivot[1] + fit.t_m[1])), float(fit.theta_rad),
                       tuple(map(tuple, np.linalg.inv(cov))))
    C = correction(fit.theta_rad, fit.t_m, pivot) @ P
    return BlockFit(block, c, fit, len(xy), "used", tuple(map(tuple, C)))
