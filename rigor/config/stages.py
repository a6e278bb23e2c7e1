"""Config sections of the method's stages. Defaults are the paper's settings (the ``paper`` preset);
the reference code's thresholds are in ``shared/reference/rigor-reference-implementation.md``."""
from __future__ import annotations

from typing import Literal

from pydantic import Field

from rigor.config.base import Section


class RenderConfig(Section):
    fov_deg: float = Field(95.0, gt=10, lt=170, description="horizontal field of view of each virtual view")
    width_px: int = Field(768, ge=16, description="width of each rendered view")
    height_px: int = Field(512, ge=16, description="height of each rendered view")


class BlocksConfig(Section):
    size_views: int = Field(32, ge=8, description="views per block (N); a multiple of 4")
    overlap_views: int = Field(16, ge=4, description="views shared by adjacent blocks (O); a multiple of 4")


class AlignConfig(Section):
    conf_ratio: float = Field(0.1, ge=0, description="pixel used if conf > ratio * min(median conf) of both blocks")
    huber_delta_m: float = Field(0.1, gt=0, description="Huber threshold of the IRLS refinement")
    max_iters: int = Field(5, ge=0, description="IRLS iterations")
    tol: float = Field(1e-9, gt=0, description="IRLS convergence tolerance")
    scale_estimator: Literal["rms_ratio", "umeyama"] = Field(
        "rms_ratio", description="scale of the weighted similarity fit (see docs/method.md)")
    min_points: int = Field(100, ge=3, description="fewer valid shared pixels fall back to aligning the shared poses")
    max_points: int = Field(65536, ge=0, description="evenly spaced subsample of the valid shared pixels (0 = all)")


class RepairConfig(Section):
    action: Literal["repair", "detect"] = Field("repair", description="repair applies validated repairs; detect only reports")
    center_depth_ratio: float = Field(0.05, gt=0, description="centre threshold = ratio x median group depth")
    fallback_center_m: float = Field(0.10, gt=0, description="centre threshold when no positive depth exists")
    rotation_deg: float = Field(5.0, gt=0, description="base-orientation threshold")
    min_inliers: int = Field(3, ge=3, le=4, description="smallest subset searched")
    check_orientation: bool = Field(True, description="also require orientation residuals within rotation_deg")
    validate_overlap: bool = Field(True, description="accept a repair only if mutual ray matches improve")
    overlap_stride_px: int = Field(4, ge=1, description="sample grid stride of the overlap check")
    overlap_conf_quantile: float = Field(0.25, ge=0, le=1, description="sample confidence floor (quantile)")
    overlap_max_depth_m: float = Field(15.0, gt=0, description="samples deeper than this are ignored")
    overlap_min_matches: int = Field(100, ge=1, description="mutual matches required")
    overlap_tol_factor: float = Field(1.5, gt=0, description="ray tolerance = factor x stride x angle per pixel")
    overlap_pairs: Literal["all", "candidate"] = Field(
        "candidate", description="pool all four adjacent pairs (reference) or only those involving v*")
    repair_loop_predictions: bool = Field(True, description="repair each side of joint loop predictions")


class RetrievalConfig(Section):
    mode: Literal["cyclic", "single_view", "none"] = Field("cyclic", description="loop retrieval mode")
    min_gap_panoramas: int = Field(80, ge=0, description="cyclic: panorama pairs with gap > this are scored")
    mean_threshold: float = Field(0.65, description="cyclic: mean of the best diagonal must exceed this")
    min_view_score: float = Field(0.50, description="cyclic: each supporting view score must reach this")
    min_support_views: int = Field(4, ge=1, le=4, description="cyclic: views that must reach min_view_score")
    nms_panoramas: int = Field(25, ge=0, description="cyclic: NMS radius in panoramas")
    legacy_min_gap_images: int = Field(160, ge=0, description="single-view: image gap (> this)")
    legacy_top_k: int = Field(20, ge=1, description="single-view: neighbours per image")
    legacy_threshold: float = Field(0.85, description="single-view: similarity threshold (>)")
    legacy_nms_images: int = Field(25, ge=0, description="single-view: NMS radius in images")
    block_rows: int = Field(1024, ge=16, description="rows per block of the blocked similarity computation")


class CrossSideConfig(Section):
    enabled: bool = Field(True, description="dense cross-side agreement check in the joint frame")
    max_points: int = Field(30000, ge=100, description="points per side after voxelisation")
    preselect_factor: int = Field(8, ge=1, description="evenly spaced preselection = factor x max_points")
    min_confidence: float = Field(0.0, description="points need conf > this")
    confidence_quantile: float = Field(0.75, ge=0, le=1, description="keep conf >= this quantile")
    voxel_m: float = Field(0.10, gt=0, description="voxel size (highest confidence wins)")
    overlap_distance_m: float = Field(0.25, gt=0, description="distance for the overlap fractions")
    min_points: int = Field(100, ge=1, description="fewer points on a side = insufficient_points")
    min_mutual: int = Field(100, ge=1, description="mutual nearest-neighbour pairs required")
    max_mutual_rmse_m: float = Field(0.25, gt=0, description="trimmed RMSE of mutual pairs")
    max_mutual_median_m: float = Field(0.15, gt=0, description="median of mutual pairs")
    min_overlap: float = Field(0.35, ge=0, le=1, description="both overlap fractions must reach this")
    trim_quantile: float = Field(0.90, gt=0, le=1, description="mutual distances above this quantile are trimmed")
    structure_check: bool = Field(
        True, description="also require the points off each side's dominant planes (floor, ceiling, large walls, "
        "which agree under a wrong placement too) to overlap; false = the reference check alone")
    min_structure_overlap: float = Field(
        0.15, ge=0, le=1, description="structure_check: both overlap fractions of the off-plane points must reach "
        "this (within overlap_distance_m)")
    plane_max_count: int = Field(6, ge=0, description="structure_check: dominant planes removed per side, at most")
    plane_min_fraction: float = Field(
        0.05, gt=0, le=1, description="structure_check: a plane is dominant with at least this share of a side's "
        "points")
    plane_distance_m: float = Field(
        0.10, gt=0, description="structure_check: points this close to a dominant plane lie on it")
    plane_hypotheses: int = Field(200, ge=1, description="structure_check: RANSAC local-plane hypotheses per plane")
    plane_seed: int = Field(0, description="structure_check: seed of the RANSAC hypotheses (deterministic)")
    min_structure_points: int = Field(
        200, ge=1, description="structure_check: fewer off-plane points on a side = insufficient_structure (fails)")


class VerifyConfig(Section):
    enabled: bool = Field(True, description="false accepts every candidate (the legacy baseline)")
    window_views: int = Field(20, ge=4, description="views per side of a joint prediction")
    max_alignment_error_m: float = Field(0.25, gt=0, description="attachment residual bound per side")
    scale_min: float = Field(0.8, gt=0, description="lowest accepted loop scale")
    scale_max: float = Field(1.25, gt=0, description="highest accepted loop scale")
    min_rig_acceptance: float = Field(0.8, ge=0, le=1, description="accepted rig groups / eligible, per side")
    cross_side: CrossSideConfig = Field(default_factory=CrossSideConfig, description="dense cross-side check")
    loops_per_block_pair: int = Field(1, ge=1, description="candidates verified per block pair (best scores)")
    attach_target: Literal["repaired", "unrepaired"] = Field(
        "repaired", description="attach each side to its block's rig-repaired poses (unrepaired = reference)")
    attach_consistent_only: bool = Field(
        True, description="leave views the rig fit marks inconsistent and cannot repair out of the attachment "
        "(false = reference: every view)")


class GraphConfig(Section):
    fix_scale: bool = Field(False, description="true keeps every block's scale (SE(3)-like graph)")
    sequential_sigma: float = Field(1.0, gt=0, description="isotropic sigma of sequential edges")
    loop_sigma: float = Field(1.0, gt=0, description="isotropic sigma of loop edges")
    robust_loss: Literal["none", "huber", "cauchy"] = Field("none", description="kernel on loop edges")
    robust_k: float = Field(1.345, gt=0, description="robust kernel width")
    max_iters: int = Field(100, ge=1, description="Levenberg-Marquardt iterations")


class FusionConfig(Section):
    conf_threshold_coef: float = Field(0.75, ge=0, description="keep conf >= coef x mean conf of the block")
    min_conf: float = Field(1e-5, ge=0, description="and conf > this")
    sample_ratio: float = Field(0.05, gt=0, le=1, description="fraction of eligible owner points kept")
    seed: int = Field(2027, description="base seed of the per-block samplers")
    cleanup_voxel_m: float = Field(0.05, gt=0, description="occupancy cleanup voxel")
    cleanup_min_points: int = Field(2, ge=1, description="points a voxel needs")
    cleanup_min_neighbors: int = Field(3, ge=1, description="occupied voxels in the 3x3x3 neighbourhood (incl. itself)")
