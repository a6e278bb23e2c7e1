"""Config of the simulated predictor (the error model is documented in docs/simulator.md).

Every error parameter is a field. ``noise`` names a preset that fills every error field the caller did not
set (a ``mode="before"`` validator), so ``SimulatorConfig(noise="gentle", rig_p_one_outlier=0.1)`` is the
gentle preset with one override, and ``model_dump()`` always holds the concrete values (cache keys see them).
Rebuild with :meth:`SimulatorConfig.model_validate` (not ``model_copy``) to switch presets.
"""
from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, model_validator

from rigor.config.base import NOT_IN_KEY, Ordered, Section, ordered_fields

# Preset values that differ from the "default" (paper-like) values given as the field defaults below.
_GENTLE: dict[str, Any] = {
    "depth_noise_sigma_log": 0.015, "depth_pixel_noise_sigma_log": 0.005, "view_depth_scale_sigma_log": 0.005,
    "block_scale_sigma_log": 0.01, "drift_scale_sigma_per_m": 0.001, "drift_yaw_sigma_deg_per_m": 0.04,
    "drift_turn_gain_sigma": 0.003, "drift_bias_scale_per_m": 0.0, "drift_bias_yaw_deg_per_m": 0.0,
    "pose_noise_center_m": 0.005, "pose_noise_rot_deg": 0.15, "focal_block_sigma_log": 0.005,
    "focal_view_sigma_log": 0.001, "rig_p_one_outlier": 0.08, "rig_p_multi_outlier": 0.04,
    "joint_center_sigma_m": 0.01, "joint_rot_sigma_deg": 0.2,
}
_PERFECT: dict[str, Any] = {
    "depth_noise_sigma_log": 0.0, "depth_pixel_noise_sigma_log": 0.0, "depth_noise_growth_per_m": 0.0,
    "view_depth_scale_sigma_log": 0.0, "block_scale_sigma_log": 0.0, "drift_scale_sigma_per_m": 0.0,
    "drift_yaw_sigma_deg_per_m": 0.0, "drift_turn_gain_sigma": 0.0, "drift_bias_scale_per_m": 0.0,
    "drift_bias_yaw_deg_per_m": 0.0, "pose_noise_center_m": 0.0, "pose_noise_rot_deg": 0.0,
    "focal_block_sigma_log": 0.0, "focal_view_sigma_log": 0.0, "rig_p_one_outlier": 0.0,
    "rig_p_multi_outlier": 0.0, "conf_scale": 1.0, "conf_depth_ref_m": 0.0, "conf_error_ref_log": 0.0,
    "joint_center_sigma_m": 0.0, "joint_rot_sigma_deg": 0.0,
}
NOISE_PRESETS: dict[str, dict[str, Any]] = {"default": {}, "gentle": _GENTLE, "perfect": _PERFECT}


class SimulatorConfig(Section):
    noise: Literal["default", "gentle", "perfect"] = Field(
        "default", description="error-model preset filling every error field not set explicitly")
    process_width_px: int = Field(504, ge=8, description="width of the predicted maps")
    process_height_px: int = Field(336, ge=8, description="height of the predicted maps")
    metric: bool = Field(True, description="false gives every block an arbitrary scale")
    seed: int = Field(0, description="seed of the error model (combined with block content)")
    latency_s_per_view: float = Field(
        0.0, ge=0, json_schema_extra=NOT_IN_KEY,
        description="least wall time of a prediction per view, seconds: the simulation's own work counts "
        "toward it, the rest is slept (no CPU); a timed stand-in for a GPU (about 0.025 for DA3-Large on an "
        "H100 at 504x336). It cannot change a prediction, so it is left out of every cache key and of the "
        "backend identity (0 = off)")

    # --- depth -------------------------------------------------------------------------------------
    depth_noise_sigma_log: float = Field(
        0.03, ge=0, description="std of the smooth multiplicative depth noise, in log depth (0.03 = ~3 %)")
    depth_noise_cell_px: int = Field(
        24, ge=1, description="correlation length of the smooth depth noise, processed pixels")
    depth_pixel_noise_sigma_log: float = Field(
        0.01, ge=0, description="std of the per-pixel white multiplicative depth noise, log depth")
    depth_noise_growth_per_m: float = Field(
        0.05, ge=0, description="both noise stds grow as (1 + growth x depth): 1/m")
    view_depth_scale_sigma_log: float = Field(
        0.01, ge=0, description="std of each view's depth scale error (depth vs its pose), log")
    block_scale_sigma_log: float = Field(
        0.02, ge=0, description="metric=true: std of each prediction's global scale error, log")
    nonmetric_scale_min: float = Field(0.25, gt=0, description="metric=false: lowest log-uniform block scale")
    nonmetric_scale_max: float = Field(4.0, gt=0, description="metric=false: highest log-uniform block scale")
    miss_depth_m: float = Field(50.0, gt=0, description="depth given to pixels without a surface (conf 0), m")
    depth_view_share: float = Field(
        0.9, ge=0, le=1, description="share of the variance of every per-view depth error (smooth field, "
        "white noise, view scale) fixed by the view itself, the same in every prediction that holds it")

    # --- drift inside a prediction (accumulates along its path, so chained blocks drift) -------------
    drift_scale_sigma_per_m: float = Field(
        0.004, ge=0, description="std of each prediction's scale-drift rate, log scale per metre of path")
    drift_yaw_sigma_deg_per_m: float = Field(
        0.3, ge=0, description="std of each prediction's yaw-drift rate, degrees per metre of path")
    drift_turn_gain_sigma: float = Field(
        0.01, ge=0, description="std of the relative error of turned yaw (0.01: a 90° turn reads 90±0.9°)")
    drift_bias_scale_per_m: float = Field(
        0.001, ge=0, description="capture-wide scale-drift bias (sign drawn from seed), log per metre")
    drift_bias_yaw_deg_per_m: float = Field(
        0.2, ge=0, description="capture-wide yaw-drift bias (sign drawn from seed), degrees per metre")

    # --- per-view pose and intrinsics ----------------------------------------------------------------
    pose_noise_center_m: float = Field(0.01, ge=0, description="std of each view's centre noise per axis, m")
    pose_noise_rot_deg: float = Field(0.3, ge=0, description="std of each view's rotation noise per axis, deg")
    focal_block_sigma_log: float = Field(0.01, ge=0, description="std of the focal error shared by a prediction, log")
    focal_view_sigma_log: float = Field(0.003, ge=0, description="std of each view's own focal error, log")

    # --- rig breaks (per panorama and prediction; rates under a 0.1 m / 5° rig test) -------------------
    rig_p_one_outlier: float = Field(0.21, ge=0, le=1, description="probability a panorama has one broken view")
    rig_p_multi_outlier: float = Field(0.22, ge=0, le=1, description="probability it has two or three")
    rig_p_three_given_multi: float = Field(0.35, ge=0, le=1, description="share of three (vs two) broken views")
    rig_break_correlation: float = Field(
        0.6, ge=0, le=1, description="share of the break draw's variance fixed per panorama across predictions")
    rig_break_length_panos: float = Field(
        6.0, gt=0, description="correlation length of the per-panorama break propensity, panoramas")
    outlier_rot_min_deg: float = Field(5.0, ge=0, description="smallest rotation error of a broken view, deg")
    outlier_rot_max_deg: float = Field(40.0, ge=0, description="largest rotation error of a broken view, deg")
    outlier_offset_min_frac: float = Field(0.1, ge=0, description="smallest centre error, x median view depth")
    outlier_offset_max_frac: float = Field(0.5, ge=0, description="largest centre error, x median view depth")
    outlier_offset_floor_m: float = Field(0.15, ge=0, description="centre error at least this, m (metric)")
    outlier_conf_factor: float = Field(0.5, ge=0, le=1, description="confidence multiplier of a broken view")

    # --- confidence -----------------------------------------------------------------------------------
    conf_scale: float = Field(4.0, gt=0, description="confidence of an error-free pixel at zero depth")
    conf_error_ref_log: float = Field(
        0.03, ge=0, description="log depth error at which confidence falls by 1/e (0 = no error term)")
    conf_depth_ref_m: float = Field(8.0, ge=0, description="confidence halves at this depth, m (0 = off)")

    # --- joint (loop) predictions of several runs ------------------------------------------------------
    joint_overlap_distance_m: float = Field(
        0.15, gt=0, description="a GT point of a later run overlaps if a first-run point is this close, m")
    joint_overlap_min_fraction: float = Field(
        0.2, ge=0, le=1, description="runs share surfaces when at least this fraction of points overlaps")
    joint_center_sigma_m: float = Field(0.03, ge=0, description="std of a true joint relative-pose centre error, m")
    joint_rot_sigma_deg: float = Field(0.5, ge=0, description="std of a true joint relative-pose rotation error, deg")
    false_loop_offset_max_m: float = Field(
        2.0, ge=0, description="false loop: hallucinated placement offset up to this, m (horizontal)")
    false_loop_yaw_noise_deg: float = Field(15.0, ge=0, description="false loop: yaw noise on a 90°-multiple, deg")
    false_loop_scale_sigma_log: float = Field(0.15, ge=0, description="false loop: scale error of the run, log")
    false_loop_break_fraction: float = Field(
        0.6, ge=0, le=1, description="false loop: share of the run's panoramas given two broken views")

    @model_validator(mode="before")
    @classmethod
    def _fill_from_preset(cls, data: Any) -> Any:
        """Fill unset error fields from the ``noise`` preset (explicit values win)."""
        if not isinstance(data, dict):
            return data
        preset = NOISE_PRESETS.get(data.get("noise", "default"), {})
        return {**preset, **data}

    @model_validator(mode="after")
    def _check_ranges(self) -> "SimulatorConfig":
        if self.rig_p_one_outlier + self.rig_p_multi_outlier > 1:
            raise ValueError("rig_p_one_outlier + rig_p_multi_outlier must not exceed 1")
        return self

    _ordered = ordered_fields(Ordered("nonmetric_scale_min", "nonmetric_scale_max"),
                              Ordered("outlier_rot_min_deg", "outlier_rot_max_deg"),
                              Ordered("outlier_offset_min_frac", "outlier_offset_max_frac"))
