"""Config of the ``localize`` stage: the walk in the floor-plan frame (``rigor localize``, ``rigor run
--floorplan``) and the per-block plan factors of ``graph.floorplan_factors`` (beyond the paper;
docs/localization.md)."""
from __future__ import annotations

from pydantic import Field

from rigor.config.base import Ordered, Section, ordered_fields


class LocalizeConfig(Section):
    band_below_camera_m: float = Field(
        0.9, ge=0, description="wall slice: lowest point kept, metres below the median camera height")
    band_above_camera_m: float = Field(
        0.4, ge=0, description="wall slice: highest point kept, metres above the median camera height")
    band_floor_clearance_m: float = Field(
        0.3, ge=0, description="wall slice: points are kept only this far above the floor (the densest height "
        "between 2.5 m and 0.3 m below the cameras; noisy floor points of an open hall would otherwise fill the "
        "slice); 0 = off")
    floor_peak_ratio: float = Field(
        4.0, gt=1, description="wall slice: a height bin counts as the floor when it holds this many times the "
        "median non-empty bin's points")
    slice_cell_m: float = Field(0.05, gt=0, description="wall slice thinned to one point per 2D cell of this size")
    max_points: int = Field(3000, ge=100, description="most slice points of a fit (seeded subsample)")
    coarse_cell_m: float = Field(0.2, gt=0, description="coarse search: cell of the plan's distance transform")
    coarse_truncate_m: float = Field(1.0, gt=0, description="coarse search: distances truncated at this (robust)")
    fine_cell_m: float = Field(0.02, gt=0, description="refinement: cell of the plan's distance transform")
    fine_truncate_m: float = Field(
        0.3, gt=0, description="refinement: distances truncated at this, so clutter and walls that are not in the "
        "plan (or not built yet) cost a constant")
    register_window_s: float | None = Field(
        10.0, gt=0, description="global fit: only the cloud points whose nearest panorama lies within this many "
        "seconds of the initial pose's time are registered (a long walk's drift elsewhere blurs its walls; the "
        "plan factors then place the rest); None = the whole cloud")
    search_radius_m: float = Field(4.0, gt=0, description="global fit: translations searched about the initial pose")
    search_yaw_deg: float = Field(
        20.0, gt=0, le=180, description="global fit: yaw searched either side of the initial pose (180 = all)")
    yaw_step_deg: float = Field(2.0, gt=0, description="coarse search: yaw step (the refinement is continuous)")
    candidates: int = Field(4, ge=2, description="separated coarse minima refined and compared")
    separation_m: float = Field(
        1.0, gt=0, description="two fits count as different answers when their slices' centres differ by more")
    separation_deg: float = Field(5.0, gt=0, description="... or their yaws differ by more than this")
    inlier_m: float = Field(0.1, gt=0, description="a slice point within this of a plan wall is an inlier")
    min_inlier_fraction: float = Field(
        0.3, gt=0, le=1, description="global fit: refused below this inlier fraction (the plan does not fit)")
    ambiguity_ratio: float = Field(
        0.9, gt=0, lt=1, description="global fit: refused when a different answer scores at least this fraction "
        "of the best's score (score = inlier fraction of the truncated fit)")
    block_track: bool = Field(
        True, description="plan factors: fit the blocks outward from the block of the given pose, each from the "
        "map correction its fitted neighbour found (a tracking registration; a drifted walk's far blocks start "
        "close to their walls); false = every block from the global fit alone")
    block_search_m: float = Field(1.5, gt=0, description="plan factors: translations searched about a block's pose")
    block_search_yaw_deg: float = Field(4.0, gt=0, description="plan factors: yaw searched about a block's pose")
    block_track_search_m: float = Field(
        0.5, gt=0, description="plan factors, tracking: translations searched about the pose the fitted neighbour "
        "predicts; grows by this much per unfitted block before it, up to block_search_m")
    block_track_search_yaw_deg: float = Field(
        2.0, gt=0, description="plan factors, tracking: yaw searched about the neighbour's prediction; grows like "
        "block_track_search_m, up to block_search_yaw_deg")
    block_relocate_after: int = Field(
        2, ge=0, description="plan factors, tracking: after this many unfitted blocks in a row the next is searched "
        "like the global fit (its ambiguity and fit refusals included) within block_relocate_*; 0 = never")
    block_relocate_m: float = Field(
        3.0, gt=0, description="plan factors, tracking: translations searched when relocating a lost block")
    block_relocate_yaw_deg: float = Field(
        10.0, gt=0, description="plan factors, tracking: yaw searched either side when relocating a lost block")
    block_min_points: int = Field(150, ge=10, description="plan factors: fewer slice points give no factor")
    block_min_inlier_fraction: float = Field(
        0.25, gt=0, le=1, description="plan factors: a block fitting the plan worse gives no factor")
    block_sigma_floor_m: float = Field(
        0.05, gt=0, description="plan factors: smallest x/y sigma of a factor (plan and wall-drawing errors)")
    block_sigma_floor_deg: float = Field(0.5, gt=0, description="plan factors: smallest yaw sigma of a factor")
    block_effective_points: int = Field(
        100, ge=1, description="plan factors: the fit's covariance counts at most this many independent points")
    plan_rounds: int = Field(
        4, ge=1, description="plan factors: rounds of (block fits from the last graph, graph with their factors); "
        "a later round sees blocks the first one found outside its window")
    block_robust_k: float = Field(
        2.0, gt=0, description="plan factors: Cauchy kernel width on the factor's whitened residual norm")
    frames_max_extrapolation_s: float = Field(
        1.0, ge=0, description="frames_map.tum: frames this far beyond the first or last panorama hold its pose")

    _ordered = ordered_fields(Ordered("fine_cell_m", "coarse_cell_m"), Ordered("fine_truncate_m", "coarse_truncate_m"))
