"""``RUN/localization/``: the walk in the floor-plan frame (docs/localization.md, docs/outputs.md).

``trajectory_map.tum`` (one row per panorama) and ``frames_map.tum`` (one row per source frame, interpolated by
``rigor.geometry.interpolate``) hold ``T_map_body``; ``reconstruction_map.ply`` the cloud in the map frame;
``overlay.png`` the fit at a glance; ``localization.json`` what was done (initial pose, registration, its
answers and inlier fraction, the per-block corrections of the plan factors).
"""
from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np

from rigor.config.localize import LocalizeConfig
from rigor.core.records import to_json
from rigor.errors import RigorError
from rigor.geometry.interpolate import interpolate_poses
from rigor.geometry.poses import pose_from_rt
from rigor.geometry.so3 import matrix_from_quat_xyzw
from rigor.io.capture import Capture
from rigor.io.ply import read_ply, write_ply
from rigor.io.tum import Trajectory, read_tum, write_tum
from rigor.method.plan.fit import global_fit
from rigor.pipeline.export.overlay import write_overlay
from rigor.pipeline.units_plan import PlanSpec, body_poses

log = logging.getLogger(__name__)
FORMAT = "rigor.localization/1"


class InitPoseError(RigorError):
    """The initial pose (--init-pose) is missing, malformed or not in the CSV."""


def parse_init_pose(value: str, sequence: str | None = None) -> tuple[float, np.ndarray]:
    """``"t x y z qx qy qz qw"`` or a CSV (``Sequence Name,Floor Plan,timestamp,tx,ty,tz,qx,qy,qz,qw``, the
    benchmark's init_gt_poses.csv) and its row ``sequence`` -> (time s, T_map_body (4, 4))."""
    parts = value.replace(",", " ").split()
    if len(parts) == 8 and not Path(value).exists():
        try:
            row = [float(p) for p in parts]
        except ValueError:
            raise InitPoseError(f"--init-pose {value!r}: expected 't x y z qx qy qz qw' or a CSV file") from None
    else:
        row = _csv_row(Path(value), sequence)
    q = np.asarray(row[4:8])
    if not np.all(np.isfinite(row)) or not 0.5 < np.linalg.norm(q) < 2.0:
        raise InitPoseError(f"--init-pose: {row} is not a finite pose with a unit quaternion (x y z w)")
    return row[0], pose_from_rt(matrix_from_quat_xyzw(q / np.linalg.norm(q)), np.asarray(row[1:4]))


def _csv_row(path: Path, sequence: str | None) -> list[float]:
    if not path.is_file():
        raise InitPoseError(f"--init-pose {path}: no such file and not 't x y z qx qy qz qw'")
    if not sequence:
        raise InitPoseError(f"--init-pose {path} is a CSV: name its row with --sequence (e.g. floor_1_2025-05-05_run_1)")
    names = []
    for line in path.read_text().splitlines():
        cells = [c.strip() for c in line.split(",")]
        if not line.strip() or line.lstrip().startswith("#") or len(cells) < 10:
            continue
        names.append(cells[0])
        if cells[0] == sequence:
            return [float(c) for c in cells[2:10]]
    raise InitPoseError(f"{path}: no row for sequence {sequence!r} (it has {', '.join(names[:6])}, ...)")


def frame_times(capture: Capture) -> tuple[np.ndarray, str]:
    """Every source frame's time (``Capture.frame_timestamps_s``), else the panoramas' times."""
    if capture.frame_timestamps_s is not None:
        return np.asarray(capture.frame_timestamps_s, dtype=np.float64), "frame_timestamps_s"
    return capture.timestamps(), "panoramas"


def _apply(T: np.ndarray, poses: np.ndarray) -> np.ndarray:
    return T[None] @ poses


def write_outputs(run_dir: Path, capture: Capture, spec: PlanSpec, T_map_world: np.ndarray, T_map_world_init: np.ndarray,
                  slice_xy: np.ndarray, record: dict, cfg: LocalizeConfig) -> dict:
    """Write ``run_dir/localization/`` from the run's reconstruction files and the fit; returns the JSON."""
    rec_dir, out = Path(run_dir) / "reconstruction", Path(run_dir) / "localization"
    out.mkdir(parents=True, exist_ok=True)
    traj = read_tum(rec_dir / "trajectory.tum")
    T_body = _apply(T_map_world, body_poses(capture, traj.poses))
    write_tum(out / "trajectory_map.tum", Trajectory(traj.timestamps_s, T_body),
              header="timestamp tx ty tz qx qy qz qw  (T_map_body per panorama; map = floor-plan frame)")
    ft, source = frame_times(capture)
    T_f, ok = interpolate_poses(traj.timestamps_s, T_body, ft, max_extrapolation_s=cfg.frames_max_extrapolation_s)
    write_tum(out / "frames_map.tum", Trajectory(ft[ok], T_f[ok]),
              header="timestamp tx ty tz qx qy qz qw  (T_map_body per source frame, interpolated; map = plan)")
    pts, cols = read_ply(rec_dir / "reconstruction.ply")
    write_ply(out / "reconstruction_map.ply", (pts @ T_map_world[:3, :3].T + T_map_world[:3, 3]).astype(np.float32), cols)
    init_xy = _apply(T_map_world_init, body_poses(capture, traj.poses))[:, :2, 3]
    T0 = np.asarray(spec.T_map_body0)
    best = record["registration"]
    write_overlay(out / "overlay.png", spec.walls(), spec.resolution_m, slice_xy, T_body[:, :2, 3], T0[:2, 3],
                  float(np.arctan2(T0[1, 2], T0[0, 2])), f"{Path(spec.plan).name}: inliers "
                  f"{100 * best['inliers']:.0f} % within {cfg.inlier_m} m, score {best['score']:.3f}"
                  + (f", {record['plan_factors']['used']} plan factors" if record.get("plan_factors") else ""),
                  init_xy)
    doc = {"format": FORMAT, "map_frame": "floor plan: bottom-left pixel = (0, 0), x right, y up, z up, metres",
           "plan": {"path": spec.plan, "sha256": spec.sha256, "resolution_m": spec.resolution_m},
           "init_pose": {"timestamp_s": spec.init_time_s, "T_map_body": spec.T_map_body0},
           "T_map_world_init": T_map_world_init.tolist(), "T_map_world": T_map_world.tolist(), **record,
           "frames": {"source": source, "written": int(ok.sum()), "outside_walk": int((~ok).sum())}}
    (out / "localization.json").write_text(json.dumps(to_json(doc), indent=1))
    log.info("localization: %d panoramas, %d frames -> %s", len(traj), int(ok.sum()), out)
    return doc


def registration_record(best, answers, pivot, n_points, camera_z_m, cfg: LocalizeConfig) -> dict:
    """The global fit's part of localization.json."""
    return {"registration": {"yaw_deg": float(np.degrees(best.theta_rad)), "t_m": list(best.t_m),
                             "score": best.score, "inliers": best.inliers, "pivot_m": list(map(float, pivot)),
                             "slice_points": n_points, "camera_z_m": camera_z_m,
                             "answers": [{"yaw_deg": float(np.degrees(a.theta_rad)), "t_m": list(a.t_m),
                                          "score": a.score, "inliers": a.inliers} for a in answers],
                             "ambiguity_ratio": cfg.ambiguity_ratio}}


def localize_files(run_dir: Path, capture: Capture, spec: PlanSpec, cfg: LocalizeConfig) -> dict:
    """``rigor localize`` without ``--refine``: the global fit of the run's trajectory and cloud, then the
    outputs; the reconstruction itself is not touched."""
    rec_dir = Path(run_dir) / "reconstruction"
    traj = read_tum(rec_dir / "trajectory.tum")
    pts, _ = read_ply(rec_dir / "reconstruction.ply")
    fit = global_fit(spec.walls(), spec.resolution_m, traj.timestamps_s, body_poses(capture, traj.poses), pts,
                     spec.init_time_s, np.asarray(spec.T_map_body0), cfg)
    record = registration_record(fit.best, fit.answers, fit.pivot, fit.n_points, fit.camera_z_m, cfg)
    return write_outputs(run_dir, capture, spec, fit.T_map_world, fit.T_map_world_init, fit.slice_xy,
                         {**record, "refined": False, "plan_factors": None}, cfg)


def write_localization(ctx, spec: PlanSpec, loc_ref, graph_ref) -> dict:
    """The recipe's localization outputs (``rigor run --floorplan``, ``rigor localize --refine``): the localize
    unit's fit, its per-block plan fits and, with plan factors, their residuals at the final graph."""
    from rigor.method.graph_plan import plan_residuals
    from rigor.pipeline.units_back import read_graph
    from rigor.pipeline.units_plan import read_localization

    rec, slice_xy = read_localization(ctx, loc_ref)
    record = registration_record(rec.best, rec.answers, rec.pivot, rec.n_points, rec.camera_z_m, ctx.cfg.localize)
    factors = None
    if ctx.cfg.graph.floorplan_factors:
        after = plan_residuals(list(read_graph(ctx, graph_ref).G), rec.factors) if rec.factors else []
        factors = {"residuals_after": after, "used": sum(1 for b in rec.blocks if b.constraint is not None), "blocks": [
            {"block": b.block, "used": b.constraint is not None, "reason": b.reason, "slice_points": b.n_points,
             "inliers": None if b.placement is None else b.placement.inliers,
             "correction_t_m": None if b.placement is None else list(b.placement.t_m),
             "correction_yaw_deg": None if b.placement is None else float(np.degrees(b.placement.theta_rad))}
            for b in rec.blocks]}
    return write_outputs(ctx.out_dir, ctx.capture, spec, np.asarray(rec.T_map_world), np.asarray(rec.T_map_world_init),
                         slice_xy, {**record, "refined": ctx.cfg.graph.floorplan_factors, "plan_factors": factors},
                         ctx.cfg.localize)
