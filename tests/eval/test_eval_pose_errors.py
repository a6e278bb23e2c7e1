"""Per-pose errors along the walk: their RMSEs are the reported ATE and RPE, and a local bump shows where it is."""
import numpy as np

from rigor.eval.association import associate
from rigor.eval.trajectory import pose_errors, trajectory_metrics
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import so3_exp


def test_rmse_of_the_per_pose_errors_is_the_reported_metric(walk):
    rng = np.random.default_rng(3)
    S = Sim3(1.0, so3_exp(np.array([0.1, 0.2, -0.4])), np.array([3.0, -1.0, 0.5]))
    est = S.apply(walk.positions + rng.normal(scale=0.05, size=walk.positions.shape))
    assoc = associate(walk.timestamps_s, est, walk.timestamps_s, walk.positions)
    m = trajectory_metrics(assoc)
    e = pose_errors(assoc, m.S_gt_est_se3)
    assert abs(np.sqrt(np.mean(e.ate_m ** 2)) - m.ate_rmse_m) < 1e-9
    assert len(e.rpe_m) == m.n_rpe_pairs and abs(np.sqrt(np.mean(e.rpe_m ** 2)) - m.rpe10_rmse_m) < 1e-9
    assert np.allclose(e.est_aligned, m.S_gt_est_se3.apply(est))


def test_a_local_error_peaks_where_it_happened(walk):
    est = walk.positions.copy()
    k = len(est) // 2
    est[k] += [2.0, 0.0, 0.0]
    assoc = associate(walk.timestamps_s, est, walk.timestamps_s, walk.positions)
    e = pose_errors(assoc, Sim3.identity())
    assert int(np.argmax(e.ate_m)) == k and abs(e.ate_m[k] - 2.0) < 1e-9
    assert np.all(np.delete(e.ate_m, k) < 1e-9)
