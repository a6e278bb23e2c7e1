"""The quality of ``bench/backend.py``'s outputs against the synthetic capture's ground truth (untimed): ATE
of the panorama trajectory and Chamfer distance / F@0.25 of the fused cloud, the way ``rigor run``'s
evaluation computes them (rigor.eval), so a faster formula that changes the outputs is measured in ATE/CD."""
from __future__ import annotations

import numpy as np

from rigor.eval.association import associate
from rigor.eval.cloud_metrics import cloud_metrics
from rigor.eval.config import EvalConfig
from rigor.eval.registration import linspace_subsample, register_cloud
from rigor.eval.trajectory import trajectory_metrics
from rigor.io.ply import read_ply
from rigor.io.tum import read_tum
from rigor.pipeline.export.outputs import panorama_poses, view_poses

MAX_CLOUD_POINTS = 300_000  # evenly spaced subsample of the fused cloud for the cloud metrics


def quality(capture, blocks, reps, G, points: np.ndarray) -> dict:
    """``ate_m`` (SE(3) fit) and ``ate_sim3_m`` of the panorama poses, ``cd_m`` and ``f25`` of the cloud."""
    gt = capture.ground_truth
    cfg = EvalConfig()
    T_views = view_poses(blocks, {b.index: r.T_block_cam for b, r in zip(blocks, reps)}, G,
                         4 * capture.n_panoramas)
    est = panorama_poses(T_views)[:, :3, 3]
    ref = read_tum(capture.gt_path(gt.trajectory))
    assoc = associate(np.asarray(capture.timestamps(), dtype=np.float64), est, ref.timestamps_s, ref.positions,
                      cfg.association)
    traj = trajectory_metrics(assoc, cfg.trajectory)
    gt_pts = read_ply(capture.gt_path(gt.cloud))[0]
    pred = linspace_subsample(np.asarray(points, dtype=np.float64), MAX_CLOUD_POINTS)
    reg = register_cloud(pred, gt_pts, traj.S_gt_est_sim3, cfg.icp)
    cm = cloud_metrics(reg.S_gt_rec.apply(pred), gt_pts, cfg.cloud.thresholds_m)
    return {"ate_m": traj.ate_rmse_m, "ate_sim3_m": traj.ate_sim3_rmse_m, "cd_m": cm.cd_m,
            "f25": cm.fscore.get(0.25, float("nan"))}
