"""Evaluate a run directory against ground truth (architecture §7-8): the entry behind ``rigor eval``.

Reads ``RUN_DIR/reconstruction/{trajectory.tum, reconstruction.ply, loops.csv, rig_repair.csv}``, computes
trajectory metrics, and, with a GT cloud, registration + ROI + cloud metrics. ``write_metrics`` publishes
``RUN_DIR/eval/metrics.json`` atomically.
"""
from __future__ import annotations

import csv
import json
import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rigor.eval.association import associate
from rigor.eval.cloud_metrics import CloudMetrics, cloud_metrics
from rigor.eval.config import EvalConfig, EvalError
from rigor.eval.registration import Registration, register_cloud
from rigor.eval.roi import Roi, build_roi, read_floorplan
from rigor.eval.run_scores import RunScore, localization_score, slam_score, write_errors_csv
from rigor.eval.trajectory import TrajectoryMetrics, trajectory_metrics
from rigor.io.ply import read_ply
from rigor.io.tum import read_tum

log = logging.getLogger(__name__)
_TRUE = {"true", "1", "yes"}


@dataclass(frozen=True)
class Metrics:
    """Everything ``metrics.json`` holds; geometry parts are None without a GT cloud, counts None when the
    CSV is absent."""

    trajectory: TrajectoryMetrics
    n_panoramas: int
    n_loops_candidates: int | None
    n_loops_accepted: int | None
    n_repairs_applied: int | None
    cloud: CloudMetrics | None = None
    registration: Registration | None = None
    roi: Roi | None = None
    n_points_pred_total: int | None = None
    n_points_gt_total: int | None = None
    slam: RunScore | None = None
    localization: RunScore | None = None

    def to_json(self) -> dict:
        """Flat contract keys first (architecture §7), then the detailed reports."""
        t = self.trajectory.to_json()
        c = self.cloud.to_json() if self.cloud else {}
        out = {k: t[k] for k in ("ate_rmse_m", "ate_sim3_rmse_m", "scale", "rpe10_rmse_m", "coverage")}
        out.update({k: c.get(k) for k in ("cd_m", "precision_25", "recall_25", "fscore_25")})
        out.update({"n_panoramas": self.n_panoramas, "n_loops_candidates": self.n_loops_candidates,
                    "n_loops_accepted": self.n_loops_accepted, "n_repairs_applied": self.n_repairs_applied})
        out["coverage_strict"] = self.slam.score.coverage_strict if self.slam else None
        out["score_slam"] = self.slam.score.score if self.slam else None
        if self.localization:
            out["score_localization"] = self.localization.score.score
            out["localization_xy_rmse_m"] = self.localization.score.rmse_m
        out.update({k: v for k, v in c.items() if k not in out})
        out["trajectory"] = t
        out["benchmark_slam"] = self.slam.to_json() if self.slam else None
        if self.localization:
            out["benchmark_localization"] = self.localization.to_json()
        out["registration"] = self.registration.to_json() if self.registration else None
        out["roi"] = self.roi.to_json() if self.roi else None
        out["n_points_pred_total"] = self.n_points_pred_total
        out["n_points_gt_total"] = self.n_points_gt_total
        return out


def count_true(path: Path, column: str) -> tuple[int, int] | None:
    """(rows, rows whose ``column`` is true) of a CSV, or None if the file is absent."""
    if not path.exists():
        return None
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f)]
    if rows and column not in rows[0]:
        raise EvalError(f"{path}: no column '{column}' (columns: {', '.join(rows[0])})")
    return len(rows), sum(1 for r in rows if str(r[column]).strip().lower() in _TRUE)


def _require(path: Path, what: str) -> Path:
    if not path.is_file():
        raise EvalError(f"{path}: {what} not found")
    return path


def _cloud(path: Path, what: str) -> np.ndarray:
    pts, _ = read_ply(_require(path, what))
    if len(pts) == 0 or not np.all(np.isfinite(pts)):
        raise EvalError(f"{path}: {what} is empty or has non-finite coordinates")
    return pts


def evaluate_run(run_dir: str | Path, gt_trajectory: str | Path, gt_cloud: str | Path | None = None,
                 floorplan: str | Path | None = None, floorplan_resolution_m: float = 0.01,
                 floor_z_m: float | None = None, ceiling_z_m: float | None = None,
                 config: EvalConfig | None = None, progress=None, localization: bool = False) -> Metrics:
    """Evaluate ``run_dir`` against a GT TUM trajectory and optionally a GT PLY cloud (GT frame, metres).

    With a floor plan (PNG, 0 = wall, ``floorplan_resolution_m`` per pixel, bottom-left = world (0, 0)) or
    explicit heights, both clouds are cropped to the ROI after registration. Raises :class:`RigorError`
    subclasses on bad input, and :class:`EvalError` when a GT cloud is given but coverage < ``min_coverage``.
    ``progress(stage, i, n)``, when given, is called after each step (trajectory; with a GT cloud also
    registration and cloud metrics).
    Beside the paper's metrics, the benchmark's SLAM score (``rigor.eval.run_scores``) and, with
    ``localization``, its localization score of ``RUN_DIR/localization/``.
    """
    steps = 1 if gt_cloud is None else 3
    tick = (lambda i: progress("evaluate", i, steps)) if progress else (lambda i: None)
    tick(0)
    cfg = config or EvalConfig()
    rec = Path(run_dir) / "reconstruction"
    est = read_tum(_require(rec / "trajectory.tum", "estimated trajectory"))
    gt = read_tum(_require(Path(gt_trajectory), "GT trajectory"))
    assoc = associate(est.timestamps_s, est.positions, gt.timestamps_s, gt.positions, cfg.association)
    traj = trajectory_metrics(assoc, cfg.trajectory)
    tick(1)
    loops = count_true(rec / "loops.csv", "accepted")
    repairs = count_true(rec / "rig_repair.csv", "applied")
    ignore = cfg.association.ignore_before_s
    base = dict(trajectory=traj, n_panoramas=len(est), n_loops_candidates=loops[0] if loops else None,
                n_loops_accepted=loops[1] if loops else None, n_repairs_applied=repairs[1] if repairs else None,
                slam=slam_score(Path(run_dir), gt, ignore),
                localization=localization_score(Path(run_dir), gt, ignore) if localization else None)
    if gt_cloud is None:
        if floorplan is not None:
            raise EvalError("--floorplan needs --gt-cloud (the ROI crops both clouds)")
        return Metrics(**base)
    if assoc.coverage < cfg.min_coverage:
        raise EvalError(f"coverage {assoc.coverage:.4f} < {cfg.min_coverage} of the GT trajectory: geometry "
                        "metrics need the trajectory initialiser; evaluate without --gt-cloud for ATE/RPE only")
    pred = _cloud(rec / "reconstruction.ply", "reconstruction cloud")
    gt_pts = _cloud(Path(gt_cloud), "GT cloud")
    roi = None
    if floorplan is not None or floor_z_m is not None or ceiling_z_m is not None:
        plan = read_floorplan(_require(Path(floorplan), "floor plan")) if floorplan is not None else None
        roi = build_roi(gt_pts, plan, floorplan_resolution_m, floor_z_m, ceiling_z_m, cfg.roi)
    gt_roi = gt_pts[roi.contains(gt_pts)] if roi else gt_pts
    if len(gt_roi) < 100:
        raise EvalError(f"only {len(gt_roi)} GT points inside the region of interest: check the floor plan, "
                        "its resolution and the floor/ceiling heights")
    reg = register_cloud(pred, gt_roi, traj.S_gt_est_sim3, cfg.icp)
    tick(2)
    aligned = reg.S_gt_rec.apply(pred)
    pred_roi = aligned[roi.contains(aligned)] if roi else aligned
    cm = cloud_metrics(pred_roi, gt_roi, cfg.cloud.thresholds_m)
    tick(3)
    return Metrics(**base, cloud=cm, registration=reg, roi=roi, n_points_pred_total=len(pred),
                   n_points_gt_total=len(gt_pts))


def to_strict_json(x):
    """NaN/inf -> None, recursively (strict JSON)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: to_strict_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_strict_json(v) for v in x]
    return x


def write_metrics(run_dir: str | Path, metrics: Metrics) -> Path:
    """Write ``RUN_DIR/eval/metrics.json`` atomically (temporary file, fsync, replace) and the per-pose
    benchmark errors to ``RUN_DIR/eval/errors.csv``; returns the metrics' path."""
    out = Path(run_dir) / "eval"
    out.mkdir(parents=True, exist_ok=True)
    scores = [s for s in (metrics.slam, metrics.localization) if s is not None]
    if scores:
        write_errors_csv(out / "errors.csv", *scores)
    path = out / "metrics.json"
    tmp = out / f".metrics.json.{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        json.dump(to_strict_json(metrics.to_json()), f, indent=2, allow_nan=False)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(path)
    return path
