"""Config sections of the method's stages. Defaults are the paper's settings (the ``paper`` preset);
where a default departs from the authors' code, ``docs/method.md`` says so."""
from __future__ import annotations

from typing import Literal

from pydantic import Field

from rigor.config.base import NOT_IN_KEY, Ordered, Section, ordered_fields


class RenderConfig(Section):
    fov_deg: float = Field(95.0, gt=10, lt=170, description="horizontal field of view of each virtual view")
    width_px: int = Field(768, ge=16, description="width of each rendered view")
    height_px: int = Field(512, ge=16, description="height of each rendered view")


class BlocksConfig(Section):
    size_views: int = Field(32, ge=8, description="views per block (N); a multiple of 4")
    overlap_views: int = Field(16, ge=4, description="views shared by adjacent blocks (O); a multiple of 4")

    _ordered = ordered_fields(Ordered("overlap_views", "size_views", strict=True))


class AlignConfig(Section):
    conf_ratio: float = Field(0.1, ge=0, description="pixel used if conf > ratio * min(median conf) of both blocks")
    huber_delta_m: float = Field(0.1, gt=0, description="Huber threshold of the IRLS refinement")
    max_iters: int = Field(5, ge=0, description="IRLS iterations")
    tol: float = Field(1e-9, gt=0, description="IRLS convergence tolerance")
    scale_estimator: Literal["rms_ratio", "umeyama"] = Field(
        "rms_ratio", description="scale of the weighted similarity fit (see docs/method.md)")
    min_points: int = Field(100, ge=3, description="fewer valid shared pixels fall back to aligning the shared poses")
    max_points: int = Field(65536, ge=0, description="evenly spaced subsample of the valid shared pixels (0 = all)")

    # A subsample smaller than min_points would make every point fit fall back to the shared poses.
    _ordered = ordered_fields(Ordered("min_points", "max_points", unless_zero=True))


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
    max_pairs_in_memory: int = Field(
        2_000_000, ge=1, json_schema_extra=NOT_IN_KEY,
        description="cyclic: passing pairs held at once before the NMS (about 50 bytes each while sorted); more, "
        "and the search runs again over score bands from the best down, the same candidates in bounded memory")
    max_per_window: int | None = Field(
        2, ge=1, description="verification budget: at most this many candidates (best scores first) whose later "
        "panorama lies in each window of window_panoramas consecutive panoramas, so that the joint predictions "
        "grow with the walk's length, not with its revisits; null = every candidate after the NMS")
    window_panoramas: int = Field(25, ge=1, description="verification budget: panoramas per window")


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

    # A side holds at most max_points points and so at most max_points mutual pairs.
    _ordered = ordered_fields(Ordered("min_points", "max_points"), Ordered("min_mutual", "max_points"))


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
    max_separation_m: float | None = Field(
        1.5, gt=0, description="a loop joins a revisit: reject (reason 'separation') a candidate whose two "
        "panoramas the joint prediction places farther apart than this, in block units (about metres); 1.5 is "
        "the paper's retrieval positive bound (a revisit is <= 1.5 m away); null = no bound (reference)")

    _ordered = ordered_fields(Ordered("scale_min", "scale_max"))


class GraphInformationConfig(Section):
    """Per-edge sigmas of ``graph.weights: information`` (docs/method.md, "Pose graph"). Floors are per axis,
    set from the simulator's sequential edges against the ground-truth relative transforms (default noise,
    fast sizes, 1.5 m block steps): loop world, 28 edges: rotation std 0.33/0.40/0.18 deg per axis with a
    -0.23 deg mean about the up axis, translation std 0.010-0.013 m, log-scale std 0.007 with a 0.004 mean;
    Hilti floor-2 plan walk, 58 edges: rotation std 0.49/0.48/0.28 deg with a -0.28 deg mean, translation std
    0.018-0.027 m (fit residuals 3x those of the loop world), log-scale 0.008 with a 0.003 mean. Loops (the
    loop world's two true ones): 0.7-1.3 deg, 0.055-0.063 m, log-scale 0.003-0.009."""

    seq_rot_deg: float = Field(
        0.4, gt=0, description="sequential edge: rotation floor per axis (independent part), deg")
    seq_trans_m: float = Field(
        0.01, gt=0, description="sequential edge: translation floor per axis (independent part), m")
    seq_log_scale: float = Field(0.007, gt=0, description="sequential edge: log-scale floor (independent part)")
    seq_bias_rot_deg: float = Field(
        0.25, ge=0, description="sequential edge: systematic rotation error per axis, the same on every edge "
        "(adds to the edge's sigma; fully correlated along the chain in the consistency check), deg")
    seq_bias_trans_m: float = Field(
        0.005, ge=0, description="sequential edge: systematic translation error per axis, m")
    seq_bias_log_scale: float = Field(0.004, ge=0, description="sequential edge: systematic log-scale error")
    loop_rot_deg: float = Field(0.7, gt=0, description="loop edge: rotation floor per axis, deg")
    loop_trans_m: float = Field(0.035, gt=0, description="loop edge: translation floor per axis, m")
    loop_log_scale: float = Field(0.01, gt=0, description="loop edge: log-scale floor")
    effective_points_max: int = Field(
        256, ge=1, description="cap on the number of independent points of a fit (depth errors are spatially "
        "correlated): the fit term is mean residual / sqrt(min(n_points, this)), points")
    nominal_spread_m: float = Field(
        3.0, gt=0, description="RMS spread of the shared points about their centroid assumed where a fit does not "
        "report it (loop attachments), m")
    bridged_factor: float = Field(
        50.0, ge=1, description="every sigma of a sequential edge without a point fit (bridged) is multiplied by this")


class GraphConfig(Section):
    weights: Literal["unit", "information"] = Field(
        "information", description="information: per-edge sigmas from the alignment and attachment residuals "
        "(graph.information); unit: the reference's isotropic sigmas sequential_sigma / loop_sigma")
    fix_scale: bool = Field(False, description="true keeps every block's scale (SE(3)-like graph)")
    scale_prior_sigma_log: float = Field(
        0.0, ge=0, description="metric scale gauge, > 0: every block is metric up to this log-scale sigma (a "
        "weak prior on each node's log-scale), so a loop-closed walk takes the blocks' robust mean scale instead "
        "of block 0's; 0 = off (the reference: the world has block 0's scale). Only for a metric predictor")
    floorplan_factors: bool = Field(
        False, description="beyond the paper: with a floor plan (rigor run --floorplan, rigor localize --refine) "
        "each block's wall slice registered to the plan adds an absolute (x, y, yaw) factor (localize section)")
    sequential_sigma: float = Field(
        1.0, gt=0, description="weights=unit: isotropic sigma of sequential edges (rad, m, log-scale alike)")
    loop_sigma: float = Field(
        1.0, gt=0, description="weights=unit: isotropic sigma of loop edges (rad, m, log-scale alike)")
    information: GraphInformationConfig = Field(
        default_factory=GraphInformationConfig, description="per-edge sigmas of weights=information")
    robust_loss: Literal["none", "huber", "cauchy"] = Field("cauchy", description="kernel on loop edges")
    robust_k: float = Field(
        3.75, gt=0, description="robust kernel width on a loop's whitened residual norm (Mahalanobis distance, "
        "sigmas); 3.75 = sqrt of the 95 % chi-square quantile of 7 degrees of freedom")
    consistency: bool = Field(
        True, description="before the solve keep the largest set of pairwise consistent loops (PCM)")
    consistency_chain: bool = Field(
        True, description="a loop must also be consistent with the sequential chain alone")
    consistency_quantile: float = Field(
        0.999, gt=0, lt=1, description="chi-square quantile (7 degrees of freedom) of the consistency tests "
        "(0.999: 24.3)")
    max_clique_exact_loops: int = Field(
        25, ge=1, description="maximum consistent set found exactly up to this many candidate loops, greedily above")
    prune: bool = Field(True, description="after the solve drop the loop with the largest residual above the bound "
                        "and solve again")
    prune_quantile: float = Field(
        0.999, gt=0, lt=1, description="prune bound: chi-square quantile (7 degrees of freedom) of a loop's "
        "whitened squared residual")
    prune_max_rounds: int = Field(10, ge=1, description="most loops dropped by pruning (one per solve)")
    max_iters: int = Field(100, ge=1, description="Levenberg-Marquardt iterations per solve")


class FusionConfig(Section):
    conf_threshold_coef: float = Field(0.75, ge=0, description="keep conf >= coef x mean conf of the block")
    min_conf: float = Field(1e-5, ge=0, description="and conf > this")
    sample_ratio: float = Field(0.05, gt=0, le=1, description="fraction of eligible owner points kept")
    seed: int = Field(2027, description="base seed of the per-block samplers")
    cleanup_voxel_m: float = Field(0.05, gt=0, description="occupancy cleanup voxel")
    cleanup_min_points: int = Field(2, ge=1, description="points a voxel needs")
    cleanup_min_neighbors: int = Field(3, ge=1, description="occupied voxels in the 3x3x3 neighbourhood (incl. itself)")


class ScaleConfig(Section):
    """Metric scale from the camera height above the floor (rigor.method.scale); off unless set."""

    camera_height_m: float | None = Field(None, gt=0, description="height of the camera centre above the floor "
                                          "(m); set it for a non-metric predictor: the walk is scaled so its "
                                          "cameras stand this high over the fitted floor, before fusion. None = off")
    stride_px: int = Field(2, ge=1, description="pixel stride of the depth samples each owned view contributes")
    min_down_angle_deg: float = Field(20.0, gt=0, lt=90, description="floor candidates: rays at least this far "
                                      "below the horizon from their camera")
    max_tilt_deg: float = Field(15.0, gt=0, lt=90, description="largest angle between a floor normal and down")
    inlier_ratio: float = Field(0.04, gt=0, le=0.5, description="inlier distance = ratio x the candidates' "
                                "90th-percentile drop below their cameras (about the camera height)")
    drop_band: float = Field(0.3, gt=0, lt=1, description="fit only candidates whose drop is at least (1 - band) "
                             "x that percentile (the floor is the lowest surface)")
    ransac_iterations: int = Field(200, ge=1, description="RANSAC plane hypotheses per block")
    min_floor_points: int = Field(100, ge=3, description="inliers a block's floor needs")
    min_inlier_fraction: float = Field(0.3, ge=0, le=1, description="and this fraction of the fitted candidates")
    min_blocks: int = Field(1, ge=1, description="blocks that must find a floor, else an error")
    seed: int = Field(11, description="base seed of the per-block RANSAC")
    normalise_predictions: bool = Field(
        True, description="scale every prediction (blocks and joint loop predictions) by its own floor before the "
        "stages after the predictor (their thresholds are metres for a metric predictor; a non-metric block may "
        "be 4x off); a prediction without a floor stays as predicted")
    block_sigma_log: float = Field(
        0.05, ge=0, description="> 0: each block's own floor gives its log-scale a prior with this sigma in the "
        "pose graph (a drifting chain scale is corrected block by block); 0: one factor for the whole walk "
        "after the graph (the median floor height)")
