import numpy as np
import pytest
from eval_fixtures import make_room

from rigor.eval.config import IcpConfig
from rigor.eval.registration import icp_scale, linspace_subsample, register_cloud, symmetric_trimmed_rmse
from rigor.geometry.sim3 import Sim3, sim3_from_matrix
from rigor.geometry.so3 import so3_exp

# What an imperfect trajectory initialiser leaves: about 1.7 deg, 0.13 m and 2 % scale about the room centre.
PERTURB = Sim3(1.02, so3_exp(np.radians([0.5, -0.5, 1.5])), np.array([0.1, -0.08, 0.03]))


@pytest.fixture(scope="module")
def clouds():
    """GT (denser) and reconstruction (sparser) as independent random samples of the same room, and the
    truth S_gt_rec."""
    gt = make_room(0.1, seed=1)
    P = _about_centre(PERTURB, gt.mean(0))
    return gt, P.inverse().apply(make_room(0.2, seed=2)), P


def _about_centre(S: Sim3, c: np.ndarray) -> Sim3:
    """Apply S about the point c (so that the offset is not dominated by the origin lever arm)."""
    return Sim3(1.0, np.eye(3), c) @ S @ Sim3(1.0, np.eye(3), -c)


def _rms_gap(S_a: Sim3, S_b: Sim3, pts: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((S_a.apply(pts) - S_b.apply(pts)) ** 2, 1))))


def test_icp_recovers_known_sim3(clouds):
    gt, rec, P = clouds
    reg = register_cloud(rec, gt, Sim3.identity())    # a deliberately wrong initialiser
    assert reg.selected == "icp", reg.reasons
    assert _rms_gap(reg.S_gt_rec, P, rec) < 0.01 < _rms_gap(Sim3.identity(), P, rec) / 10
    assert abs(reg.S_gt_rec.s - PERTURB.s) < 5e-4
    floor = symmetric_trimmed_rmse(P.apply(rec), gt)   # the objective at the truth: sampling distance
    assert reg.rmse_icp_m < 1.02 * floor < 0.8 * reg.rmse_init_m


def test_icp_not_kept_when_it_does_not_improve(clouds):
    gt, rec, P = clouds
    reg = register_cloud(rec, gt, P)                   # already exact: nothing to gain
    assert reg.selected == "trajectory"
    assert any("improvement" in r for r in reg.reasons)
    assert reg.S_gt_rec is P


def test_icp_rejected_by_sanity_bounds(clouds):
    gt, rec, _ = clouds
    reg = register_cloud(rec, gt, Sim3.identity(), IcpConfig(max_rotation_deg=1.0))
    assert reg.selected == "trajectory" and any("rotation" in r for r in reg.reasons)


def test_icp_disabled_keeps_init(room):
    reg = register_cloud(room, room, Sim3.identity(), IcpConfig(enabled=False))
    assert reg.selected == "trajectory"


def test_matches_open3d_scaled_icp(clouds):
    """Cross-check: open3d's (untrimmed) point-to-point ICP with scaling lands on the same transform."""
    import open3d as o3d

    gt, src, P = clouds
    ours, _ = icp_scale(src, gt)
    pcs, pct = o3d.geometry.PointCloud(), o3d.geometry.PointCloud()
    pcs.points, pct.points = o3d.utility.Vector3dVector(src), o3d.utility.Vector3dVector(gt)
    T = np.eye(4)
    for d in (2.0, 1.0, 0.5, 0.25):
        T = o3d.pipelines.registration.registration_icp(
            pcs, pct, d, T, o3d.pipelines.registration.TransformationEstimationPointToPoint(with_scaling=True),
            o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=30)).transformation
    theirs = sim3_from_matrix(T)
    assert _rms_gap(ours, theirs, src) < 0.01 < _rms_gap(Sim3.identity(), theirs, src) / 10
    assert _rms_gap(P, theirs, src) < 0.01 and abs(theirs.s - ours.s) < 1e-3


def test_helpers_are_deterministic_and_pure(room):
    sub = linspace_subsample(room, 1000)
    assert len(sub) == 1000 and np.array_equal(sub, linspace_subsample(room, 1000))
    assert np.array_equal(sub[0], room[0]) and np.array_equal(sub[-1], room[-1])
    before = room.copy()
    assert symmetric_trimmed_rmse(room, room) == 0.0
    np.testing.assert_array_equal(room, before)
