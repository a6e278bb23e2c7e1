"""Metric scale from the floor (``scale`` stage, beyond the paper): for a non-metric predictor, the known
camera height above the floor fixes the walk's scale.

Per block, the floor is fitted to the block's own points that lie steeply below its cameras, in the block's
own frame (rays at least ``min_down_angle_deg`` below the horizon; "down" = +y, the gravity axis of the
block's first view, a level view of a gravity-aligned panorama): RANSAC over planes whose normal is within
``max_tilt_deg`` of down, inliers within ``inlier_ratio`` of the candidates' 90th-percentile drop below their
cameras (the floor is the lowest surface), then a least-squares refit; only candidates whose drop is within
``drop_band`` of that percentile are fitted (every point of a level floor lies one camera height below the
camera that sees it; wall bases lie higher). The block's camera height ``h_k`` is the median distance of its
owned view centres above its plane (block units). Fewer than ``min_blocks`` floors is a
:class:`FloorNotFoundError`.

With ``normalise_predictions`` every prediction (each block's, each joint loop prediction) is first scaled
by its own floor, measured the same way on its predicted poses (:func:`scaled_prediction`), so the stages after
the predictor, whose thresholds are metres for a metric predictor, see metric-sized blocks.

Two ways to use the floors of the repaired blocks (``block_sigma_log``):

- > 0 (default): every block's log-scale gets a prior at ``log(camera_height_m / h_k)`` in the pose graph
  (:func:`floor_priors`, rigor.method.graph_priors), so a chain whose scale drifts is corrected block by block;
- 0: one factor after the graph, ``camera_height_m`` / the median world height ``s_k h_k`` of the blocks
  (:func:`floor_scale`), every block transform scaled about the world origin (the first cut: it cannot undo
  a drifting scale).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from rigor.config.stages import ScaleConfig
from rigor.core.prediction import BlockPrediction
from rigor.core.records import JsonRecord
from rigor.errors import RigorError
from rigor.geometry.sim3 import Sim3
from rigor.method.graph_priors import ScalePriors

# Stage declaration (rigor/pipeline/stage_keys.py): bump VERSION when the output changes.
VERSION = "2"
CONFIG_SECTIONS = ("scale",)
DOWN = np.array([0.0, 1.0, 0.0])  # a block's frame: the OpenCV frame of a level view: y down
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


def _heights(floors: list[BlockFloor], cfg: ScaleConfig, scales: list[float] | None = None) -> np.ndarray:
    """Camera heights (NaN where none) of ``floors``, times the blocks' world ``scales``; a
    :class:`FloorNotFoundError` when fewer than ``min_blocks`` blocks found a floor."""
    h = np.array([f.height if np.isfinite(f.height) and f.height > 0 else np.nan for f in floors])
    if scales is not None:
        h = h * np.asarray(scales, dtype=np.float64)
    n = int(np.isfinite(h).sum())
    if n < cfg.min_blocks:
        raise FloorNotFoundError(
            f"scale.camera_height_m: a floor was found below the cameras in {n} of {len(floors)} blocks "
            f"(at least {cfg.min_blocks} needed); the lower part of the views must see a level floor. Drop "
            "--camera-height-m (scale stays the predictor's) or lower scale.min_blocks / scale.min_inlier_fraction")
    return h


def floor_priors(floors: list[BlockFloor], cfg: ScaleConfig) -> ScalePriors:
    """Per-block log-scale priors of the pose graph: block k should have world scale ``camera_height_m /
    h_k`` (its own floor, block units), sigma ``block_sigma_log``; NaN where a block found no floor."""
    h = _heights(floors, cfg)
    return ScalePriors(tuple(float(v) for v in np.log(float(cfg.camera_height_m) / h)), float(cfg.block_sigma_log),
                       f"camera height {cfg.camera_height_m} m over each block's floor")


def floor_scale(floors: list[BlockFloor], cfg: ScaleConfig, scales: list[float] | None = None) -> FloorScale:
    """The walk's one scale factor from the blocks' floors: ``camera_height_m`` / the median over the blocks
    that found one of their world height (``h_k`` times the block's world scale ``scales[k]``, 1 if None)."""
    h = _heights(floors, cfg, scales)
    height = float(np.median(h[np.isfinite(h)]))
    return FloorScale(float(cfg.camera_height_m) / height, float(cfg.camera_height_m), height, tuple(floors))


def scaled_prediction(pred: BlockPrediction, factor: float) -> BlockPrediction:
    """``pred`` with its geometry in units ``factor`` times larger (depth and camera translations; intrinsics,
    confidence and colours as they were); ``info["floor_factor"]`` records it."""
    T = pred.T_block_cam.copy()
    T[:, :3, 3] *= factor
    return dataclasses.replace(pred, depth=(pred.depth * np.float32(factor)).astype(np.float32), T_block_cam=T,
                               info={**pred.info, "floor_factor": float(factor)})


def scaled(G: list[Sim3], s: float) -> list[Sim3]:
    """Block transforms with the world scaled by ``s`` about its origin: ``Sim3(s, I, 0) @ G_k``."""
    S = Sim3(float(s), np.eye(3), np.zeros(3))
    return [S @ g for g in G]
