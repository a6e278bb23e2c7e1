import json
import math

import numpy as np
import pytest

from rigor.eval.association import associate
from rigor.eval.config import EvalError
from rigor.eval.trajectory import rpe_pairs, rpe_rmse, trajectory_metrics
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import so3_exp


def _metrics(t, est, gt):
    return trajectory_metrics(associate(t, est, t, gt))


def test_self_gives_zero(walk):
    m = _metrics(walk.timestamps_s, walk.positions, walk.positions)
    assert m.ate_rmse_m < 1e-12 and m.ate_sim3_rmse_m < 1e-12 and m.rpe10_rmse_m < 1e-12
    assert m.coverage == 1.0 and abs(m.scale - 1) < 1e-12
    json.dumps(m.to_json())


def test_rigid_motion_is_removed(walk):
    S = Sim3(1.0, so3_exp(np.array([0.3, -0.2, 1.1])), np.array([40.0, -3.0, 2.0]))
    m = _metrics(walk.timestamps_s, S.apply(walk.positions), walk.positions)
    assert m.ate_rmse_m < 1e-9 and m.rpe10_rmse_m < 1e-9
    assert abs(m.scale - 1.0) < 1e-9


def test_scaled_estimate_only_sim3_is_zero(walk):
    S = Sim3(0.5, so3_exp(np.array([0.0, 0.0, 0.7])), np.array([1.0, 2.0, 3.0]))
    m = _metrics(walk.timestamps_s, S.apply(walk.positions), walk.positions)
    assert m.ate_sim3_rmse_m < 1e-9 and abs(m.scale - 2.0) < 1e-9
    assert m.ate_rmse_m > 0.5   # no scale in the paper's ATE


def test_gaussian_noise_gives_sigma_sqrt3():
    rng = np.random.default_rng(7)
    n, sigma = 20000, 0.05
    t = np.arange(n) / 3.0
    gt = np.stack([np.cos(t / 50) * 30, np.sin(t / 40) * 20, 0.2 * np.sin(t / 7)], 1)
    m = _metrics(t, gt + rng.normal(0, sigma, gt.shape), gt)
    assert abs(m.ate_rmse_m - sigma * math.sqrt(3)) < 0.02 * sigma * math.sqrt(3)


def test_rpe_pairs_horizon_and_tolerance():
    t = np.array([0.0, 1.0, 10.04, 11.2, 20.0, 20.1])
    i, j = rpe_pairs(t)
    # 0 -> 10.04 (|dt-10| = 0.04 ok); 1 -> 11.2 (0.2 too far); 10.04 -> 20.0 (0.04 ok); 11.2 -> 20.1 (1.1 no)
    assert list(zip(i, j)) == [(0, 2), (2, 4)]


def test_rpe_of_known_linear_drift():
    t = np.arange(0, 60, 1 / 3)
    gt = np.stack([t, np.zeros_like(t), np.zeros_like(t)], 1)
    drift = np.array([0.02, -0.01, 0.0])        # m/s, accumulates along the walk
    e, n = rpe_rmse(t, gt + t[:, None] * drift, gt)
    assert n > 100 and abs(e - 10 * np.linalg.norm(drift)) < 1e-9


def test_rpe_without_pairs_is_nan_and_null_in_json():
    t = np.arange(0, 5, 1 / 3)
    gt = np.stack([t, t ** 2, np.zeros_like(t)], 1)
    m = _metrics(t, gt, gt)
    assert math.isnan(m.rpe10_rmse_m) and m.n_rpe_pairs == 0
    assert m.to_json()["rpe10_rmse_m"] is None


def test_too_few_matches_is_an_error():
    t = np.arange(5.0)
    with pytest.raises(EvalError, match="same clock"):
        trajectory_metrics(associate(t, np.zeros((5, 3)), t + 100, np.zeros((5, 3))))
