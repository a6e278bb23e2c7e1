"""The simulated predictor's error model, on a tiny analytic ground truth (two box rooms)."""
from __future__ import annotations

import functools
import itertools

import numpy as np
import pytest

from rigor.backends.protocols import Predictor, ViewInput
from rigor.config.simulator import SimulatorConfig
from rigor.config.stages import RenderConfig
from rigor.errors import BackendError
from rigor.geometry.camera import pixel_rays
from rigor.geometry.poses import invert_pose, pose_from_rt
from rigor.geometry.so3 import proj_so3, rotation_angle_deg
from rigor.geometry.views import pano_rotation_from_heading, view_poses_from_pano, view_rotation
from rigor.io.capture import Capture, Panorama
from rigor.synthetic.simulator import SimulatedPredictor

RENDER = RenderConfig(width_px=48, height_px=32)
SMALL = {"process_width_px": 24, "process_height_px": 16}
ROOM_A = (np.array([-6.0, -5.0, 0.0]), np.array([6.0, 5.0, 3.0]))
ROOM_B = (np.array([94.0, -5.0, 0.0]), np.array([106.0, 5.0, 3.0]))


class TwoRooms:
    """Fake ground truth: panoramas 0..999 walk circles (r = 3 m, ~0.3 m apart) in room A, 1000.. in room B."""

    def pano_pose(self, p: int) -> np.ndarray:
        ang = 0.1 * p
        centre = np.array([3 * np.cos(ang), 3 * np.sin(ang), 1.5]) + (np.array([100.0, 0, 0]) if p >= 1000 else 0)
        return pose_from_rt(pano_rotation_from_heading(ang + np.pi / 2), centre)

    def pose(self, view_id: int) -> np.ndarray:
        return _fake_pose(view_id).copy()

    def depth(self, view_id: int, K, width, height) -> np.ndarray:
        T = self.pose(view_id)
        lo, hi = ROOM_B if view_id // 4 >= 1000 else ROOM_A
        d = pixel_rays(K, height, width) @ T[:3, :3].T  # world directions with camera z = 1
        c = T[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(d > 0, (hi - c) / d, (lo - c) / d)
        return np.nanmin(np.where(t > 0, t, np.inf), axis=-1).astype(np.float32)


@functools.lru_cache(maxsize=None)
def _fake_pose(view_id: int) -> np.ndarray:
    p, v = divmod(view_id, 4)
    return view_poses_from_pano(TwoRooms().pano_pose(p))[v]


def views(panos, image=None):
    img = np.zeros((RENDER.height_px, RENDER.width_px, 3), np.uint8) if image is None else image
    return [ViewInput(img, p, v, 10.0 + p / 3) for p in panos for v in range(4)]


def predictor(**kw) -> SimulatedPredictor:
    return SimulatedPredictor(SimulatorConfig(**{**SMALL, **kw}), None, RENDER, gt=TwoRooms())


def rig_consistent(T4: np.ndarray, centre_m=0.1, rot_deg=5.0) -> int:
    """Largest subset (4, 3 or 0) of a panorama's views consistent with a shared-centre rig."""
    for size in (4, 3):
        for sub in itertools.combinations(range(4), size):
            C = np.median(T4[list(sub), :3, 3], axis=0)
            B = np.stack([T4[v, :3, :3] @ view_rotation(v).T for v in sub])
            U = proj_so3(B.sum(axis=0))
            if (np.all(np.linalg.norm(T4[list(sub), :3, 3] - C, axis=1) <= centre_m)
                    and np.all(rotation_angle_deg(U, B) <= rot_deg)):
                return size
    return 0


def test_identity_says_simulated_and_is_a_predictor():
    pred = predictor()
    assert isinstance(pred, Predictor)
    ident = pred.identity
    assert ident["kind"] == "simulated" and ident["simulated"] is True
    assert "simulated" in ident["notice"].lower() and ident["config"]["rig_p_one_outlier"] == 0.21


def test_capture_without_ground_truth_is_refused(tmp_path):
    cap = Capture(root=str(tmp_path), equirect_size=(64, 32),
                  panoramas=(Panorama(index=0, timestamp_s=0.0, file="a.png"),))
    with pytest.raises(BackendError, match="--predictor da3"):
        SimulatedPredictor(SimulatorConfig(), cap, RENDER)


def test_perfect_preset_is_exact():
    pred = predictor(noise="perfect")
    out = pred.predict(views(range(10, 18)))
    gt = TwoRooms()
    Tw = np.stack([gt.pose(g) for g in range(40, 72)])
    np.testing.assert_allclose(out.T_block_cam, invert_pose(Tw[0]) @ Tw, atol=1e-9)
    D = np.stack([gt.depth(g, pred.K, 24, 16) for g in range(40, 72)])
    np.testing.assert_allclose(out.depth, D, rtol=1e-6)
    np.testing.assert_allclose(out.K, np.broadcast_to(pred.K, (32, 3, 3)))
    assert np.all(out.conf == 1.0) and out.info["broken_views"] == []
    assert out.images.shape == (32, 16, 24, 3)


def test_noise_presets_fill_and_overrides_win():
    assert SimulatorConfig(noise="perfect").pose_noise_rot_deg == 0.0
    cfg = SimulatorConfig.model_validate({"noise": "gentle", "rig_p_one_outlier": 0.3})
    assert cfg.rig_p_one_outlier == 0.3 and cfg.rig_p_multi_outlier == 0.04
    with pytest.raises(ValueError):
        SimulatorConfig(rig_p_one_outlier=0.7, rig_p_multi_outlier=0.5)


def test_deterministic_and_keyed_by_view_ids():
    a, b = predictor().predict(views(range(20, 28))), predictor().predict(views(range(20, 28)))
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(a.T_block_cam, b.T_block_cam)
    np.testing.assert_array_equal(a.conf, b.conf)
    shifted = predictor().predict(views(range(21, 29)))  # shares 7 panoramas, other ids: other noise
    assert not np.allclose(shifted.depth[:28], a.depth[4:])
    other_seed = predictor(seed=1).predict(views(range(20, 28)))
    assert not np.allclose(other_seed.depth, a.depth)
    img = np.full((32, 48, 3), 200, np.uint8)  # pixels do not change the prediction
    np.testing.assert_array_equal(predictor().predict(views(range(20, 28), img)).depth, a.depth)


def _shared_view_disagreement(**kw) -> float:
    """Std of the log-depth difference of the 16 views two overlapping blocks share, per-view medians removed
    (block scale, drift and view scale are per-view constants)."""
    a = predictor(**kw).predict(views(range(20, 28)))
    b = predictor(**kw).predict(views(range(24, 32)))
    e = np.log(a.depth[16:].astype(np.float64) / b.depth[:16])
    return float(np.std(e - np.median(e, axis=(1, 2), keepdims=True)))


def test_depth_error_is_mostly_the_views_own():
    independent = _shared_view_disagreement(depth_view_share=0.0)
    default = _shared_view_disagreement()  # 0.9: disagreement sqrt(2 x 0.1) / sqrt(2) ~ 0.32 of independent
    assert SimulatorConfig().depth_view_share == 0.9
    assert 0.2 < default / independent < 0.45, (default, independent)
    # share 1: only per-view constants differ (and the depth-growth factor, through the blocks' drift)
    assert _shared_view_disagreement(depth_view_share=1.0) < 0.01 * independent


@pytest.mark.slow
def test_rig_break_rates_match_the_paper():
    """~57 % fully rig-consistent, ~78 % with >= 3 consistent views (0.1 m / 5° test), many panoramas."""
    pred = predictor(process_width_px=12, process_height_px=8)
    counts = []
    for k in range(250):
        out = pred.predict(views(range(8 * k, 8 * k + 8)))
        counts += [rig_consistent(out.T_block_cam[4 * i:4 * i + 4]) for i in range(8)]
    counts = np.array(counts)
    full, three = np.mean(counts == 4), np.mean(counts >= 3)
    assert abs(full - 0.57) < 0.04, full
    assert abs(three - 0.78) < 0.04, three


def test_gentle_and_perfect_rigs():
    for noise, lo in (("perfect", 1.0), ("gentle", 0.8)):
        pred = predictor(noise=noise, process_width_px=12, process_height_px=8)
        c = [rig_consistent(pred.predict(views(range(8 * k, 8 * k + 8))).T_block_cam[4 * i:4 * i + 4])
             for k in range(10) for i in range(8)]
        assert np.mean(np.array(c) == 4) >= lo


def test_yaw_drift_accumulates_along_the_path():
    """Only a capture-wide yaw bias: the yaw error grows linearly with path length (0.3 m per panorama)."""
    zero = {k: v for k, v in SimulatorConfig(noise="perfect").model_dump().items() if k != "noise"}
    pred = predictor(**{**zero, "drift_bias_yaw_deg_per_m": 1.0})
    out = pred.predict(views(range(0, 16)))
    gt = TwoRooms()
    Tw = np.stack([gt.pose(g) for g in range(64)])
    T_gt = invert_pose(Tw[0]) @ Tw
    err = rotation_angle_deg(out.T_block_cam[::4, :3, :3], T_gt[::4, :3, :3])
    step = np.linalg.norm(gt.pano_pose(1)[:3, 3] - gt.pano_pose(0)[:3, 3])
    np.testing.assert_allclose(err, step * np.arange(16), atol=1e-6)
    # rig intact despite drift
    assert all(rig_consistent(out.T_block_cam[4 * i:4 * i + 4], 1e-6, 1e-6) == 4 for i in range(16))


def test_chained_blocks_drift_apart():
    """Two blocks chained on their 16 shared views: the second inherits the first's end drift."""
    zero = {k: v for k, v in SimulatorConfig(noise="perfect").model_dump().items() if k != "noise"}
    pred = predictor(**{**zero, "drift_bias_yaw_deg_per_m": 1.0, "drift_bias_scale_per_m": 0.01})
    b0, b1 = pred.predict(views(range(0, 8))), pred.predict(views(range(4, 12)))
    # chain with the shared view 16 (pano 4, view 0): T_b0_b1 = T_b0_cam16 inv(T_b1_cam16)
    T01 = b0.T_block_cam[16] @ invert_pose(b1.T_block_cam[0])
    gt = TwoRooms()
    Tw = np.stack([gt.pose(g) for g in range(48)])
    T_gt = invert_pose(Tw[0]) @ Tw
    err_b0_end = rotation_angle_deg(b0.T_block_cam[28, :3, :3], T_gt[28, :3, :3])
    err_b1_end = rotation_angle_deg((T01 @ b1.T_block_cam[28])[:3, :3], T_gt[44, :3, :3])
    step = np.linalg.norm(gt.pano_pose(1)[:3, 3] - gt.pano_pose(0)[:3, 3])
    assert err_b0_end == pytest.approx(7 * step, abs=1e-6)
    assert err_b1_end == pytest.approx(11 * step, abs=1e-6)  # 4 panoramas in b0, then 7 in b1


def test_confidence_falls_with_depth_error():
    pred = predictor(rig_p_one_outlier=0.0, rig_p_multi_outlier=0.0)
    out = pred.predict(views(range(30, 38)))
    gt = TwoRooms()
    D = np.stack([gt.depth(g, pred.K, 24, 16) for g in range(120, 152)])
    e = np.log(out.depth / D)
    e = np.abs(e - np.median(e, axis=(1, 2), keepdims=True))  # remove per-view scale factors
    from scipy.stats import spearmanr
    rho = spearmanr(e.ravel(), out.conf.ravel()).statistic
    assert rho < -0.3, rho
    assert np.all(out.conf >= 0)


def test_broken_views_have_lower_confidence():
    pred = predictor()
    out = pred.predict(views(range(40, 48)))
    broken = np.isin(np.arange(160, 192), out.info["broken_views"])
    assert broken.any() and (~broken).any()
    assert out.conf[broken].mean() < out.conf[~broken].mean()


def test_misses_get_far_depth_and_zero_confidence():
    class Open(TwoRooms):
        def depth(self, view_id, K, width, height):
            d = super().depth(view_id, K, width, height)
            d[:4] = np.nan
            return d
    pred = SimulatedPredictor(SimulatorConfig(**SMALL), None, RENDER, gt=Open())
    out = pred.predict(views(range(2)))
    assert np.all(out.conf[:, :4] == 0) and np.all(out.depth[:, :4] > 30)
    assert np.all(out.conf[:, 4:] > 0)


def _relative(T, i, j):
    return invert_pose(T[i]) @ T[j]


def test_joint_true_loop_keeps_the_true_relative_pose():
    pred = predictor(rig_p_one_outlier=0.0, rig_p_multi_outlier=0.0)
    # panoramas 0.. and 63.. (one circle later: 0.1 * 63 ≈ 2π) revisit the same place in room A
    vs = views(range(0, 5))[:20] + views(range(63, 68))[:20]
    out = pred.predict(vs)
    assert out.info["joint"][0]["shares_surfaces"] is True
    gt = TwoRooms()
    T_gt = _relative(np.stack([gt.pose(0), gt.pose(4 * 63)]), 0, 1)
    T_pr = _relative(out.T_block_cam, 0, 20)
    assert np.linalg.norm(T_pr[:3, 3] - T_gt[:3, 3]) < 0.3
    assert rotation_angle_deg(T_pr[:3, :3], T_gt[:3, :3]) < 3.0


def test_joint_false_loop_hides_the_true_pose_and_breaks_rigs():
    pred = predictor()
    vs = views(range(0, 5)) + views(range(1000, 1005))
    out = pred.predict(vs)
    assert out.info["joint"][0]["shares_surfaces"] is False
    gt = TwoRooms()
    true_dist = np.linalg.norm(gt.pose(4000)[:3, 3] - gt.pose(0)[:3, 3])
    assert true_dist > 90
    pred_dist = np.linalg.norm(_relative(out.T_block_cam, 0, 20)[:3, 3])
    assert pred_dist < 10.0  # superimposed on run a's place, not 100 m away
    side_b = [rig_consistent(out.T_block_cam[20 + 4 * i:24 + 4 * i]) for i in range(5)]
    assert np.mean(np.array(side_b) >= 3) < 0.8  # fails the 80 % rig-acceptance gate
