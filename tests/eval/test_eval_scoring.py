"""The benchmark's scoring (rigor.eval.scoring): strict 10 ms matching, the SLAM score against an independent
implementation (evo's association and alignment + the challenge's formula), the localization score."""
import math

import numpy as np
import pytest
from eval_fixtures import make_walk

from rigor.eval.scoring import score_trajectory, strict_match
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import so3_exp

C_CHALLENGE = math.log(100.0) / 10.0   # the challenge README's constant, 0.46051701859880917


def test_strict_match_closed_form():
    est = np.array([0.0, 0.1, 0.2, 0.5])
    gt = np.array([-0.02, 0.0, 0.009, 0.105, 0.2101, 0.3, 0.51, 0.6])
    np.testing.assert_array_equal(strict_match(est, gt), [-1, 0, 0, 1, -1, -1, 3, -1])


def _evo_score(gt, t_est, p_est):
    """Independent: evo associates (nearest stamp, max_diff 10 ms) and aligns (Umeyama, no scale); the score
    is the README's formula with its own constant."""
    from evo.core import sync
    from evo.core.trajectory import PoseTrajectory3D

    quat = np.tile([1.0, 0.0, 0.0, 0.0], (len(gt), 1))
    ref = PoseTrajectory3D(positions_xyz=gt.positions, orientations_quat_wxyz=quat, timestamps=gt.timestamps_s)
    est = PoseTrajectory3D(positions_xyz=p_est, orientations_quat_wxyz=np.tile([1.0, 0, 0, 0], (len(p_est), 1)),
                           timestamps=t_est)
    ref, est = sync.associate_trajectories(ref, est, max_diff=0.01)
    est.align(ref, correct_scale=False)
    e = np.linalg.norm(est.positions_xyz - ref.positions_xyz, axis=1)
    return float(np.mean(100.0 * np.exp(-C_CHALLENGE * e))), len(e)


def test_score_slam_equals_an_independent_implementation():
    gt = make_walk(n=900, rate_hz=30.0)                        # 30 s at 30 Hz, positions in metres
    rng = np.random.default_rng(5)
    keep = np.ones(len(gt), bool)
    keep[rng.choice(len(gt), 5, replace=False)] = False        # 5 of 900 frames without a pose: 99.4 %
    S = Sim3(1.0, so3_exp(np.array([0.1, -0.3, 1.2])), np.array([4.0, -2.0, 0.7]))   # any frame (SLAM)
    t_est = gt.timestamps_s[keep] + rng.uniform(-0.004, 0.004, keep.sum())         # clocks within 4 ms
    p_est = S.apply(gt.positions[keep] + rng.normal(0, 0.3, (keep.sum(), 3)))
    ours = score_trajectory("slam", t_est, p_est, gt.timestamps_s, gt.positions)
    theirs, n = _evo_score(gt, t_est, p_est)
    assert ours.n_matched == n == 895 and ours.coverage_strict == pytest.approx(895 / 900)
    assert 50 < ours.score < 90 and ours.score == pytest.approx(theirs, rel=1e-4)
    # a whole-second offset leaves nothing within 10 ms: coverage 0, score 0
    assert score_trajectory("slam", t_est + 1.005, p_est, gt.timestamps_s, gt.positions).score == 0.0


def test_a_3hz_trajectory_covers_a_tenth_of_30hz_and_scores_zero():
    gt = make_walk(n=900, rate_hz=30.0)
    every10 = slice(0, None, 10)
    s = score_trajectory("slam", gt.timestamps_s[every10], gt.positions[every10], gt.timestamps_s, gt.positions)
    assert s.coverage_strict == pytest.approx(0.1, abs=0.002) and s.score == 0.0 and s.rmse_m < 1e-9


def test_ignore_before_and_low_coverage():
    gt = make_walk(n=300, rate_hz=30.0)
    t0 = gt.timestamps_s[0]
    # the first 5 s have no estimate: scored only when they are not ignored
    late = gt.timestamps_s >= t0 + 5.0
    t, p = gt.timestamps_s[late], gt.positions[late]
    assert score_trajectory("slam", t, p, gt.timestamps_s, gt.positions).score == 0.0
    s = score_trajectory("slam", t, p, gt.timestamps_s, gt.positions, ignore_before_s=t0 + 5.0)
    assert s.coverage_strict == 1.0 and s.score == pytest.approx(100.0)


def test_localization_is_not_aligned_and_ignores_z():
    gt = make_walk(n=300, rate_hz=30.0)
    up = gt.positions + [0.0, 0.0, 5.0]
    assert score_trajectory("localization", gt.timestamps_s, up, gt.timestamps_s, gt.positions).score == \
        pytest.approx(100.0)
    shifted = gt.positions + [0.6, 0.8, 0.0]                   # 1 m in x-y, not undone by any alignment
    s = score_trajectory("localization", gt.timestamps_s, shifted, gt.timestamps_s, gt.positions)
    assert s.score == pytest.approx(100.0 * math.exp(-C_CHALLENGE), rel=1e-4) and s.rmse_m == pytest.approx(1.0)
    assert score_trajectory("slam", gt.timestamps_s, shifted, gt.timestamps_s, gt.positions).score == \
        pytest.approx(100.0)
