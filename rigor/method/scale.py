"""Metric scale from the floor (``scale`` stage, beyond the paper): for a non-metric predictor, the known
camera height above the floor fixes the walk's scale before fusion.

Per block, the floor is fitted to the block's own points that lie steeply below its cameras (rays at least
``min_down_angle_deg`` below the horizon, world "down" = +y, the gravity axis of block 0's panorama frame):
RANSAC over planes whose normal is within ``max_tilt_deg`` of down, inliers within ``inlier_ratio`` of the
candidates' 90th-percentile drop below their cameras (the floor is the lowest surface), then a least-squares
refit; only candidates whose drop is within ``drop_band`` of that percentile are fitted (every point of a
level floor lies one camera height below the camera that sees it; wall bases lie higher). The block's camera height is the median distance
of its owned view centres above its plane (world units). The walk's height is the median over the blocks
that found a floor, and every block transform is scaled about the world origin by
``camera_height_m / height``; fewer than ``min_blocks`` floors is a :class:`FloorNotFoundError`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rigor.config.stages import ScaleConfig
from rigor.core.records import JsonRecord
from rigor.errors import RigorError
from rigor.geometry.sim3 import Sim3

# Stage declaration (rigor/pipeline/stage_keys.py): bump VERSION when the output changes.
VERSION = "1"
CONFIG_SECTIONS = ("scale",)
DOWN = np.array([0.0, 1.0, 0.0])  # world = block 0's OpenCV frame of a gravity-aligned panorama: y down
DROP_PERCENTILE = 90.0  # the floor is the lowest surface below the cameras: its drop sets the inlier scale


class FloorNotFoundError(RigorError):
    """No floor plane below the trajectory: the camera-height scale cannot be measured."""


@dataclass(frozen=True)
class BlockFloor(JsonRecord):
    """One block's floor: ``height`` of its cameras above it (world units, NaN when none was found),
    ``n_candidates`` points fitted (steeply below the cameras, near the lowest drop), ``n_inliers`` on the
    plane, ``tilt_deg`` of its normal."""

    block: int
    height: float
    n_candidates: int
    n_inliers: int
    tilt_deg: float


@dataclass(frozen=True)
class FloorScale(JsonRecord):
    """The scale applied to every block transform (``S = Sim3(scale, I, 0) @ G``) and its evidence."""

    scale: float
    camera_height_m: float
    height_world: float
    blocks: tuple[BlockFloor, ...]


def floor_candidates(X_world: np.ndarray, centres: np.ndarray, cfg: ScaleConfig) -> np.ndarray:
    """Mask (M,) of points ``X_world`` (M, 3) seen from ``centres`` (M, 3) at least ``min_down_angle_deg``
    below the horizon."""
    d = X_world - centres
    n = np.linalg.norm(d, axis=1)
    return (n > 0) & (d @ DOWN >= np.sin(np.radians(cfg.min_down_angle_deg)) * n)


def fit_floor(points: np.ndarray, drop: float, cfg: ScaleConfig, seed: int) -> tuple[np.ndarray, float, np.ndarray] | None:
    """RANSAC plane ``n . x + d = 0`` (``n`` unit, pointing down) through ``points`` (M, 3) with a normal within
    ``max_tilt_deg`` of down; ``drop`` (world units) sets the inlier distance. Returns (n, d, inlier mask) or
    None when fewer than ``min_floor_points`` fit."""
    if len(points) < max(3, cfg.min_floor_points):
        return None
    rng = np.random.default_rng(seed)
    tol = cfg.inlier_ratio * drop
    cos_tilt = np.cos(np.radians(cfg.max_tilt_deg))
    best, best_count = None, 0
    for _ in range(cfg.ransac_iterations):
        a, b, c = points[rng.choice(len(points), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm == 0:
            continue
        n = n / norm * np.sign(n @ DOWN or 1.0)
        if n @ DOWN < cos_tilt:
            continue
        inl = np.abs(points @ n - n @ a) < tol
        if inl.sum() > best_count:
            best, best_count = inl, int(inl.sum())
    if best is None or best_count < cfg.min_floor_points or best_count < cfg.min_inlier_fraction * len(points):
        return None
    P = points[best]
    mean = P.mean(axis=0)
    n = np.linalg.svd(P - mean, full_matrices=False)[2][-1]
    n = n * np.sign(n @ DOWN or 1.0)
    inl = np.abs((points - mean) @ n) < tol
    return n, float(-n @ mean), inl


def block_floor(block: int, X_world: np.ndarray, centres: np.ndarray, own_centres: np.ndarray,
                cfg: ScaleConfig) -> BlockFloor:
    """The floor of one block: points ``X_world`` (M, 3) and the centres (M, 3) of the views that saw them;
    ``own_centres`` (V, 3) the block's owned view centres (all world)."""
    cand = floor_candidates(X_world, centres, cfg)
    drops = (X_world[cand] - centres[cand]) @ DOWN
    drop = float(np.percentile(drops, DROP_PERCENTILE)) if len(drops) else 0.0
    P = X_world[cand][drops >= (1.0 - cfg.drop_band) * drop]  # a level floor lies ~one camera height down
    fit = fit_floor(P, drop, cfg, seed=cfg.seed + block) if drop > 0 else None
    if fit is None:
        return BlockFloor(block, float("nan"), int(len(P)), 0, float("nan"))
    n, d, inl = fit
    height = float(np.median(-(own_centres @ n + d)))
    tilt = float(np.degrees(np.arccos(np.clip(n @ DOWN, -1.0, 1.0))))
    return BlockFloor(block, height, int(len(P)), int(inl.sum()), tilt)


def floor_scale(floors: list[BlockFloor], cfg: ScaleConfig) -> FloorScale:
    """The walk's scale from the blocks' floors (median height over the blocks that found one)."""
    h = np.array([f.height for f in floors if np.isfinite(f.height) and f.height > 0])
    if len(h) < cfg.min_blocks:
        raise FloorNotFoundError(
            f"scale.camera_height_m: a floor was found below the cameras in {len(h)} of {len(floors)} blocks "
            f"(at least {cfg.min_blocks} needed); the lower part of the views must see a level floor. Drop "
            "--camera-height-m (scale stays the predictor's) or lower scale.min_blocks / scale.min_inlier_fraction")
    height = float(np.median(h))
    return FloorScale(float(cfg.camera_height_m) / height, float(cfg.camera_height_m), height, tuple(floors))


def scaled(G: list[Sim3], s: float) -> list[Sim3]:
    """Block transforms with the world scaled by ``s`` about its origin: ``Sim3(s, I, 0) @ G_k``."""
    S = Sim3(float(s), np.eye(3), np.zeros(3))
    return [S @ g for g in G]
