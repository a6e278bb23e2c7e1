"""Evaluation settings. Defaults are the paper's protocol as the authors' code
evaluates it; see ``docs/evaluation.md``."""
from __future__ import annotations

from pydantic import Field

from rigor.config.base import Ordered, Section, ordered_fields
from rigor.errors import RigorError


class EvalError(RigorError):
    """Evaluation inputs are unusable (missing files, too little overlap with ground truth, bad ROI)."""


class AssociationConfig(Section):
    max_gap_s: float = Field(0.75, gt=0, description="largest estimate bracket gap interpolated across")
    exact_tol_s: float = Field(1e-9, gt=0, description="GT and estimate times closer than this match exactly")
    ignore_before_s: float | None = Field(None, description="GT samples with t < this are not eligible "
                                          "(absolute time; the Hilti challenge uses 10005.0)")


class TrajectoryConfig(Section):
    rpe_horizon_s: float = Field(10.0, gt=0, description="RPE time horizon")
    rpe_tolerance_s: float = Field(0.05, ge=0, description="largest |t_j - t_i - horizon| of an RPE pair")


class IcpConfig(Section):
    enabled: bool = Field(True, description="propose a scale-adjusting ICP refinement of the trajectory Sim(3)")
    max_correspondence_m: tuple[float, ...] = Field((2.0, 1.0, 0.5, 0.25),
                                                    description="coarse-to-fine correspondence distances")
    iterations_per_stage: int = Field(12, ge=1, description="ICP iterations per stage")
    trim_percentile: float = Field(80.0, gt=0, le=100, description="keep pairs at or below this percentile")
    min_pairs: int = Field(50, ge=3, description="a stage stops when fewer pairs remain")
    max_points: int = Field(250_000, ge=100, description="deterministic linspace subsample size per cloud")
    min_rel_improvement: float = Field(0.005, ge=0, description="ICP kept only if the symmetric trimmed "
                                       "RMSE improves by at least this fraction")
    min_abs_improvement_m: float = Field(1e-5, ge=0, description="and by at least this much (m): float32 "
                                         "round-off of an exact initialiser is no improvement")
    fitness_distance_m: float = Field(0.5, gt=0, description="distance of the pre-ICP source fitness")
    min_fitness: float = Field(0.05, ge=0, le=1, description="least pre-ICP source fitness")
    max_translation_m: float = Field(2.0, gt=0, description="largest ICP displacement of the source centroid")
    max_rotation_deg: float = Field(12.0, gt=0, description="largest ICP rotation")
    scale_range: tuple[float, float] = Field((0.5, 2.0), description="allowed ICP scale interval")

    # A stage sees at most max_points pairs, so min_pairs above it would stop every stage.
    _ordered = ordered_fields(Ordered("min_pairs", "max_points"), Ordered("scale_range[0]", "scale_range[1]"))


class RoiConfig(Section):
    margin_m: float = Field(0.05, ge=0, description="footprint dilation (the paper's 5 cm)")
    z_margin_m: float = Field(0.05, ge=0, description="slack below the floor and above the ceiling")
    closing_radius_m: float = Field(1.5, ge=0, description="morphological closing of the walls before the "
                                    "outside is flood-filled: closes facade gaps narrower than twice this")
    z_bin_m: float = Field(0.05, gt=0, description="bin width of the z histogram for floor/ceiling peaks")


class CloudConfig(Section):
    thresholds_m: tuple[float, ...] = Field((0.05, 0.10, 0.25, 0.50), description="P/R/F thresholds")


class EvalConfig(Section):
    association: AssociationConfig = Field(default_factory=AssociationConfig, description="timestamp association")
    trajectory: TrajectoryConfig = Field(default_factory=TrajectoryConfig, description="ATE / RPE")
    min_coverage: float = Field(0.99, ge=0.99, le=1.0, description="coverage the geometry metrics require")
    icp: IcpConfig = Field(default_factory=IcpConfig, description="geometry registration")
    roi: RoiConfig = Field(default_factory=RoiConfig, description="region of interest")
    cloud: CloudConfig = Field(default_factory=CloudConfig, description="cloud metrics")
