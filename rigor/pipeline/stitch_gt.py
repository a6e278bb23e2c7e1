"""Ground truth of a capture stitched from a synthetic bag (``rigor synth --format rosbag``).

The bag's ``gt/`` (beside the bag folder) holds ``trajectory_cam0.tum`` (T_world_cam0 at every cam0 stamp),
``cloud.ply`` and ``world.json``. The stitched capture's ground truth is *the levelled rig*: panorama i's
pose is ``T_world_P = T_world_cam0(t_i) R_cam0_P``, with the levelling the stitch actually applied
(``R_pano_body``), so the simulated predictor sees what the stitched image shows. A bag walk has no people:
the person masks are empty and no range images are written (the simulator ray-casts the rebuilt world).
"""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np

from rigor.errors import CaptureError
from rigor.geometry.interpolate import interpolate_poses
from rigor.io.capture import GroundTruth, Panorama
from rigor.io.tum import Trajectory, read_tum, write_tum

STAMP_TOLERANCE_S = 1e-3


def write_stitched_gt(bag_dir: Path, root: Path, panos: list[Panorama]) -> GroundTruth:
    """Write ``root/gt/`` for ``panos`` (with their ``R_pano_body``) from the bag's ground truth."""
    src = Path(bag_dir).parent / "gt"
    traj = read_tum(src / "trajectory_cam0.tum")
    t = np.array([p.timestamp_s for p in panos])
    T, valid = interpolate_poses(traj.timestamps_s, traj.poses, t, max_extrapolation_s=STAMP_TOLERANCE_S)
    if not valid.all():
        raise CaptureError(f"{src / 'trajectory_cam0.tum'}: no ground-truth pose at {t[~valid][0]:.6f} s")
    R_P_cam0 = np.stack([np.array(p.R_pano_body).reshape(3, 3) for p in panos])
    T_world_P = T.copy()
    T_world_P[:, :3, :3] = T[:, :3, :3] @ np.swapaxes(R_P_cam0, 1, 2)
    (root / "gt/masks").mkdir(parents=True)
    (root / "gt/depth").mkdir()
    write_tum(root / "gt/trajectory.tum", Trajectory(t, T_world_P),
              header="timestamp tx ty tz qx qy qz qw  (T_world_pano of the levelled rig)")
    shutil.copyfile(src / "cloud.ply", root / "gt/cloud.ply")
    shutil.copyfile(src / "trajectory_cam0.tum", root / "gt/trajectory_cam0.tum")
    first = cv2.imread(str(root / panos[0].file), cv2.IMREAD_GRAYSCALE)
    empty = np.zeros_like(first)
    for p in panos:
        cv2.imwrite(str(root / f"gt/masks/{p.index:06d}.png"), empty)
    world = json.loads((src / "world.json").read_text())
    return GroundTruth(trajectory="gt/trajectory.tum", cloud="gt/cloud.ply", depth_dir="gt/depth",
                       mask_dir="gt/masks", world=world)
