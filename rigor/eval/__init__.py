"""Evaluation against ground truth, as in the paper and its reference code (see docs/evaluation.md):
timestamp association, ATE / RPE-10 s, Sim(3) + scale-ICP registration, floor-plan ROI, Chamfer and P/R/F."""
from rigor.eval.association import Association, associate
from rigor.eval.cloud_metrics import CloudMetrics, cloud_metrics
from rigor.eval.config import EvalConfig, EvalError
from rigor.eval.evaluate import Metrics, evaluate_run, write_metrics
from rigor.eval.registration import Registration, icp_scale, register_cloud
from rigor.eval.roi import Roi, build_roi, floor_ceiling_from_cloud, footprint_from_floorplan
from rigor.eval.trajectory import TrajectoryMetrics, rpe_pairs, trajectory_metrics

__all__ = ["Association", "associate", "CloudMetrics", "cloud_metrics", "EvalConfig", "EvalError", "Metrics",
           "evaluate_run", "write_metrics", "Registration", "icp_scale", "register_cloud", "Roi", "build_roi",
           "floor_ceiling_from_cloud", "footprint_from_floorplan", "TrajectoryMetrics", "rpe_pairs",
           "trajectory_metrics"]
