"""What ``rigor view`` shows of a run directory (docs/outputs.md): the fused cloud subsampled to a budget,
the panorama cameras along the trajectory, the loop candidates as edges and, when given, a floor plan.

Frames: without an evaluation everything stays in the run's y-down world (block 0's frame); with
``RUN/eval/metrics.json`` it is moved into the ground truth's z-up frame (cloud by the evaluation's
registration, cameras by the ATE's rigid fit), the frame a floor plan lives in.
"""
from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rigor.errors import RigorError
from rigor.eval.registration import linspace_subsample
from rigor.eval.roi import read_floorplan
from rigor.geometry.gravity import Frame
from rigor.geometry.sim3 import Sim3
from rigor.io.ply import read_ply
from rigor.io.tum import read_tum


class ViewerError(RigorError):
    """A run directory the viewer cannot show (missing files, a plan without an evaluation)."""


@dataclass(frozen=True)
class ViewerScene:
    """``points`` (N, 3) float32 and ``colors`` (N, 3) uint8 of the cloud; ``T_world_cam`` (P, 4, 4) the
    panorama cameras (view 0's OpenCV frame); ``loops`` (L, 2, 3) edge end points with ``accepted`` (L,)
    bool; ``frame`` of all of them; ``plan`` (H, W) uint8 with ``plan_resolution_m`` (z-up frame only)."""

    points: np.ndarray
    colors: np.ndarray
    T_world_cam: np.ndarray
    loops: np.ndarray
    accepted: np.ndarray
    frame: Frame
    plan: np.ndarray | None = None
    plan_resolution_m: float = 0.01


def _require(path: Path, what: str) -> Path:
    if not path.is_file():
        raise ViewerError(f"{path}: {what} not found; is this a finished run directory (rigor run --out)?")
    return path


def loop_edges(path: Path, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Verified loop candidates of loops.csv as (L, 2, 3) segments between panorama ``centres`` and (L,) bool."""
    if not path.is_file():
        return np.zeros((0, 2, 3)), np.zeros(0, bool)
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("verified", "").lower() == "true"]
    segs = np.array([[centres[int(r["pano_a"])], centres[int(r["pano_b"])]] for r in rows]).reshape(-1, 2, 3)
    return segs, np.array([r.get("accepted", "").lower() == "true" for r in rows], bool)


def load_scene(run_dir: str | Path, max_points: int = 200_000, plan: str | Path | None = None,
               plan_resolution_m: float = 0.01) -> ViewerScene:
    """The scene of ``run_dir`` (see the module docstring); ``max_points`` caps the cloud (evenly spaced)."""
    rec = Path(run_dir) / "reconstruction"
    pts, cols = read_ply(_require(rec / "reconstruction.ply", "reconstruction cloud"))
    keep = linspace_subsample(np.arange(len(pts)), max_points) if len(pts) > max_points else np.arange(len(pts))
    pts = np.asarray(pts, np.float64)[keep]
    cols = np.full((len(pts), 3), 200, np.uint8) if cols is None else np.asarray(cols, np.uint8)[keep]
    T = read_tum(_require(rec / "trajectory.tum", "trajectory")).poses.copy()
    metrics_path = Path(run_dir) / "eval" / "metrics.json"
    frame: Frame = "y-down"
    if metrics_path.is_file():
        m = json.loads(metrics_path.read_text())
        reg = m.get("registration")
        if reg and m.get("trajectory"):
            pts = Sim3.from_json(reg["S_gt_rec"]).apply(pts)
            S = Sim3.from_json(m["trajectory"]["S_gt_est_se3"])
            T = S.apply_pose(T)
            frame = "z-up"
    if plan is not None and frame != "z-up":
        raise ViewerError(f"--plan needs the run's evaluation ({metrics_path}, with a GT cloud) to place the "
                          "plan: run `rigor eval RUN --gt-trajectory ... --gt-cloud ...` first")
    segs, acc = loop_edges(rec / "loops.csv", T[:, :3, 3])
    return ViewerScene(pts.astype(np.float32), cols, T, segs, acc, frame,
                       read_floorplan(plan) if plan is not None else None, plan_resolution_m)
