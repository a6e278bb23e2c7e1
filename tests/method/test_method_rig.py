"""Virtual-rig fitting, overlap validation and repair (rigor/method/repair/)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rigor.config.stages import RepairConfig
from rigor.core.prediction import BlockPrediction
from rigor.errors import PredictionError
from rigor.geometry.camera import intrinsics_from_hfov, pixel_rays
from rigor.geometry.poses import pose_from_rt
from rigor.geometry.so3 import rot_x, rot_y, rot_z, so3_exp
from rigor.geometry.views import view_rotations
from rigor.method.repair.overlap import validate_repair
from rigor.method.repair.rig_fit import center_threshold, fit_rig, repair_block

TILT = rot_x(np.radians(4.0)) @ rot_z(np.radians(-3.0)) @ rot_y(0.7)  # common tilt + heading of the rig
CENTER = np.array([0.4, -0.2, 1.3])
BOX_LO, BOX_HI = np.array([-3.0, -1.6, -4.0]), np.array([5.0, 1.4, 3.0])  # a room around the rig (metres)
H, W = 336, 504  # DA3's processed size
K95 = intrinsics_from_hfov(W, H, 95.0) @ np.diag([1.02, 1.02, 1.0])  # "predicted" K, a little off nominal


def rig_poses(U=TILT, C=CENTER) -> np.ndarray:
    """Exact camera-to-block poses of views 0..3: (4, 4, 4)."""
    Q = view_rotations()
    return np.stack([pose_from_rt(U @ Q[v], C) for v in range(4)])


def perturbed(T: np.ndarray, v: int, offset_m=(0.0, 0.0, 0.0), tilt_deg=0.0, axis=(1.0, 0.0, 0.0)) -> np.ndarray:
    T = T.copy()
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    T[v, :3, :3] = so3_exp(np.radians(tilt_deg) * axis) @ T[v, :3, :3]
    T[v, :3, 3] += offset_m
    return T


def box_depth(T: np.ndarray, K=K95, h=H, w=W) -> np.ndarray:
    """z-depth (h, w) float32 of the inside of an axis-aligned box seen from camera-to-world pose T."""
    rays = pixel_rays(K, h, w)  # z = 1, so the ray parameter is the z-depth
    d = rays @ T[:3, :3].T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d > 0, (BOX_HI - T[:3, 3]) / d, (BOX_LO - T[:3, 3]) / d)
    t = np.where(np.isfinite(t) & (t > 0), t, np.inf).min(axis=-1)
    return t.astype(np.float32)


def box_panorama(T_true: np.ndarray):
    depth = np.stack([box_depth(T_true[v]) for v in range(4)])
    return depth, np.ones_like(depth), np.stack([K95] * 4)


def prediction(T: np.ndarray, depth: np.ndarray, conf=None, K=None) -> BlockPrediction:
    n, h, w = depth.shape
    conf = np.ones_like(depth) if conf is None else conf
    K = np.stack([intrinsics_from_hfov(w, h, 95.0)] * n) if K is None else K
    return BlockPrediction(depth.astype(np.float32), conf.astype(np.float32), K, T,
                           np.zeros((n, h, w, 3), np.uint8))


def const_depth(n: int, value=4.0) -> np.ndarray:
    return np.full((n, 6, 9), value, np.float32)


CFG = RepairConfig()
NO_VAL = RepairConfig(validate_overlap=False)


def test_exact_rig_with_common_tilt_is_kept():
    T = rig_poses()
    fit = fit_rig(T, const_depth(4), CFG)
    assert fit.accepted and fit.n_inliers == 4 and fit.inliers == (0, 1, 2, 3)
    assert fit.candidate_view is None and fit.T_candidate is None
    np.testing.assert_allclose(fit.center, CENTER, atol=1e-12)
    np.testing.assert_allclose(fit.U, TILT, atol=1e-12)
    assert fit.residual_center_m.max() < 1e-12 and fit.residual_rot_deg.max() < 1e-5
    T_block = np.concatenate([T, rig_poses(C=CENTER + 1.0)])
    res = repair_block(prediction(T_block, const_depth(8)), range(8, 16), CFG)
    assert np.array_equal(res.T_block_cam, T_block) and res.n_applied == 0
    assert [d.accepted for d in res.decisions] == [True, True] and res.acceptance_ratio == 1.0


@pytest.mark.parametrize("v", [0, 1, 2, 3])
def test_single_outlier_is_repaired(v):
    truth = rig_poses()
    T = perturbed(truth, v, offset_m=(0.5, 0.0, 0.0), tilt_deg=35.0, axis=(1, 0, 1))
    fit = fit_rig(T, const_depth(4), CFG)
    assert fit.accepted and fit.n_inliers == 3 and fit.inliers == tuple(u for u in range(4) if u != v)
    assert fit.candidate_view == v
    np.testing.assert_allclose(fit.center, CENTER, atol=1e-12)  # the median of three exact centres
    np.testing.assert_allclose(fit.T_candidate, truth[v], atol=1e-12)
    assert fit.residual_center_m[v] == pytest.approx(0.5) and fit.residual_rot_deg[v] == pytest.approx(35.0)
    res = repair_block(prediction(T, const_depth(4)), [4, 5, 6, 7], NO_VAL)
    (d,) = res.decisions
    assert d.applied and d.validated is None and res.n_applied == 1
    np.testing.assert_allclose(res.T_block_cam[v], truth[v], atol=1e-12)
    others = [u for u in range(4) if u != v]
    assert np.array_equal(res.T_block_cam[others], T[others])  # inliers keep their raw poses, bit for bit


def test_two_plus_two_split_abstains():
    T = rig_poses()
    T[2:, :3, 3] += [1.0, 0.0, 0.0]
    fit = fit_rig(T, const_depth(4), CFG)
    assert not fit.accepted and fit.n_inliers == 0 and fit.candidate_view is None and fit.reason
    res = repair_block(prediction(T, const_depth(4)), range(4), CFG)
    assert np.array_equal(res.T_block_cam, T) and res.acceptance_ratio == 0.0
    assert res.decisions[0].eligible and not res.decisions[0].accepted


def test_rotation_only_outlier_needs_the_orientation_check():
    T = perturbed(rig_poses(), 1, tilt_deg=20.0, axis=(0, 1, 0))
    on = fit_rig(T, const_depth(4), CFG)
    assert on.accepted and on.candidate_view == 1 and on.inliers == (0, 2, 3)
    off = fit_rig(T, const_depth(4), RepairConfig(check_orientation=False))
    assert off.accepted and off.n_inliers == 4 and off.candidate_view is None


def test_partial_panoramas_at_block_edges_are_ineligible_and_untouched():
    ids = list(range(6, 26))  # pano 1 (views 2, 3), panos 2..5 complete, pano 6 (views 0, 1)
    T = np.concatenate([rig_poses(C=CENTER + i) for i in range(7)])[6:26]
    T[0, :3, 3] += 3.0  # outliers inside the partial panoramas
    T[-1, :3, :3] = rot_x(0.8) @ T[-1, :3, :3]
    T = perturbed(T, 4 * 2 + 1, offset_m=(0.6, 0, 0))  # row 9 = pano 3, view 3
    res = repair_block(prediction(T, const_depth(20)), ids, NO_VAL)
    eligible = {d.pano_index: d.eligible for d in res.decisions}
    assert eligible == {1: False, 2: True, 3: True, 4: True, 5: True, 6: False}
    assert res.n_eligible == 4 and res.n_applied == 1
    assert np.array_equal(res.T_block_cam[[0, 1, 18, 19]], T[[0, 1, 18, 19]])
    assert not np.allclose(res.T_block_cam[9], T[9])
    np.testing.assert_allclose(res.T_block_cam[9, :3, 3], CENTER + 3, atol=1e-12)


def test_view_ids_must_match_the_prediction():
    with pytest.raises(PredictionError):
        repair_block(prediction(rig_poses(), const_depth(4)), range(5), CFG)


def test_center_threshold_is_a_depth_ratio():
    assert center_threshold(const_depth(4, 4.0), CFG) == pytest.approx(0.20)
    fit = fit_rig(rig_poses(), const_depth(4, 4.0), CFG)
    assert fit.tau_c_m == pytest.approx(0.20) and fit.tau_r_deg == 5.0
    d = np.array([np.nan, -1.0, 0.0, 2.0, 3.0, 10.0, np.inf])
    assert center_threshold(d, CFG) == pytest.approx(0.05 * 3.0)  # finite positive only
    assert center_threshold(np.full((4, 3, 3), np.nan), CFG) == pytest.approx(0.10)
    assert center_threshold(np.zeros((4, 3, 3)), RepairConfig(fallback_center_m=0.3)) == 0.3
    # tau_c decides: a 0.15 m offset is an outlier at 2 m depth (0.10) but not at 4 m (0.20).
    T = perturbed(rig_poses(), 0, offset_m=(0.15, 0, 0))
    assert fit_rig(T, const_depth(4, 2.0), CFG).candidate_view == 0
    assert fit_rig(T, const_depth(4, 4.0), CFG).n_inliers == 4


def test_non_finite_poses_abstain():
    T = rig_poses()
    T[2, 0, 0] = np.nan
    fit = fit_rig(T, const_depth(4), CFG)
    assert not fit.accepted and "non-finite" in fit.reason


# --- overlap validation: a box room, views rendered at 95° hfov (5° of overlap between neighbours) ------


@pytest.fixture(scope="module")
def box():
    truth = rig_poses()
    bad = perturbed(truth, 2, offset_m=(0.3, 0.0, 0.2), tilt_deg=17.0)
    return truth, bad, box_panorama(truth)


@pytest.mark.parametrize("pairs", ["candidate", "all"])
def test_overlap_accepts_an_improving_repair_and_rejects_a_worsening_one(box, pairs):
    truth, bad, (depth, conf, K) = box
    cfg = RepairConfig(overlap_pairs=pairs)
    good = validate_repair(depth, conf, K, bad, truth, 2, cfg)
    assert good.accepted and good.n_matches >= 300
    assert good.median_repaired < 0.02 and good.median_raw > 0.05 and good.p90_repaired < good.p90_raw
    if pairs == "all":  # the two pairs without view 2 are unchanged and dilute the raw median
        assert good.median_raw < validate_repair(depth, conf, K, bad, truth, 2, RepairConfig()).median_raw
    worse = validate_repair(depth, conf, K, truth, bad, 2, cfg)
    assert not worse.accepted and worse.n_matches == good.n_matches
    assert worse.median_repaired > worse.median_raw
    json.dumps(good.to_json(), allow_nan=False)


def test_overlap_needs_enough_matches_and_candidate_pooling_counts_only_its_pairs(box):
    truth, bad, (depth, conf, K) = box
    conf = conf.copy()
    conf[2] = 0.0
    conf[2, 150:170, :12] = 1.0  # the candidate keeps a small patch of its seam with view 1 only
    only = validate_repair(depth, conf, K, bad, truth, 2, RepairConfig(overlap_pairs="candidate"))
    pooled = validate_repair(depth, conf, K, bad, truth, 2, RepairConfig(overlap_pairs="all"))
    assert 0 < only.n_matches < 100 and not only.accepted  # too little evidence about view 2
    # The reference pooling counts the unaffected pairs (0,1) and (3,0) too, and accepts on the same evidence.
    assert pooled.n_matches >= 100 + only.n_matches and pooled.accepted


def test_repair_block_applies_only_validated_repairs(box):
    truth, bad, (depth, conf, K) = box
    res = repair_block(prediction(bad, depth, conf, K), range(4), CFG)
    (d,) = res.decisions
    assert d.candidate_view == 2 and d.validated and d.applied
    np.testing.assert_allclose(res.T_block_cam, truth, atol=1e-9)
    conf0 = conf.copy()
    conf0[2] = 0.0  # no evidence at all: the repair cannot be validated and is not applied
    res0 = repair_block(prediction(bad, depth, conf0, K), range(4), CFG)
    assert res0.decisions[0].validated is False and not res0.decisions[0].applied
    assert np.array_equal(res0.T_block_cam, bad) and res0.decisions[0].overlap.n_matches == 0


def test_detect_mode_reports_but_changes_nothing(box):
    truth, bad, (depth, conf, K) = box
    pred = prediction(bad, depth, conf, K)
    res = repair_block(pred, range(4), RepairConfig(action="detect"))
    (d,) = res.decisions
    assert d.accepted and d.candidate_view == 2 and d.validated and not d.applied
    assert np.array_equal(res.T_block_cam, bad) and res.n_applied == 0
    assert res.T_block_cam is not pred.T_block_cam


def test_repair_is_deterministic_pure_and_reports_flat_rows(box):
    truth, bad, (depth, conf, K) = box
    pred = prediction(np.concatenate([bad, truth]), np.concatenate([depth] * 2), np.concatenate([conf] * 2),
                      np.concatenate([K] * 2))
    T_before = pred.T_block_cam.copy()
    a = repair_block(pred, range(8, 16), CFG)
    b = repair_block(pred, range(8, 16), CFG)
    assert np.array_equal(pred.T_block_cam, T_before)  # input never mutated
    assert np.array_equal(a.T_block_cam, b.T_block_cam) and a.rows() == b.rows()
    rows = a.rows()
    assert [r["pano_index"] for r in rows] == [2, 3] and [r["applied"] for r in rows] == [True, False]
    assert all(isinstance(v, (int, float, str, bool, type(None))) for r in rows for v in r.values())
    assert rows[0]["residual_center_m_v2"] == pytest.approx(np.hypot(0.3, 0.2))
    assert rows[0]["overlap_n_matches"] > 100 and rows[1]["overlap_n_matches"] is None
    assert len({tuple(r) for r in rows}) == 1  # same columns in every row
    json.dumps(rows, allow_nan=False)
