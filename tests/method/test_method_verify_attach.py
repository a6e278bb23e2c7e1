"""Loop attachment targets: repaired block poses and views the rig fit marks inconsistent left out
(docs/method.md, "Quirk fixed: attachment targets"), against the reference behaviour."""
from __future__ import annotations

import json
import math

import numpy as np

from rigor.config import load_config
from rigor.core.prediction import BlockPrediction
from rigor.geometry.camera import intrinsics_from_hfov
from rigor.geometry.poses import pose_from_rt
from rigor.geometry.so3 import rot_x, rot_z
from rigor.geometry.views import pano_rotation_from_heading, view_poses_from_pano
from rigor.method.blocks import Block
from rigor.method.loops.verify import LoopVerification, attach, block_target, consistent_views
from rigor.method.repair.rig_fit import repair_block

H, W = 24, 32
BLOCK = Block(0, 0, 32, 0, 32)  # panoramas 0..7
SIDE = (8, 28)  # panoramas 2..6


def _rig_prediction(seed: int = 0) -> BlockPrediction:
    """An exact 8-panorama block: rig poses along a curve, smooth random depth, confidence 1."""
    rng = np.random.default_rng(seed)
    T = np.concatenate([view_poses_from_pano(pose_from_rt(pano_rotation_from_heading(0.2 * p),
                                                          [0.4 * p, 0.05 * p * p, 1.5])) for p in range(8)])
    yy, xx = np.mgrid[0:H, 0:W]
    depth = np.stack([2.0 + rng.uniform(0, 2) + 0.5 * np.sin(xx / 5 + i) + 0.3 * np.cos(yy / 4) for i in range(32)])
    K = np.tile(intrinsics_from_hfov(W, H, 95.0), (32, 1, 1))
    return BlockPrediction(depth.astype(np.float32), np.ones((32, H, W), np.float32), K, T,
                           np.zeros((32, H, W, 3), np.uint8))


def _break(pred: BlockPrediction, views: list[int], deg: float = 20.0) -> BlockPrediction:
    T = pred.T_block_cam.copy()
    for g in views:
        T[g, :3, :3] = rot_x(np.radians(deg)) @ T[g, :3, :3]
        T[g, :3, 3] += [0.3, -0.2, 0.1]
    return BlockPrediction(pred.depth, pred.conf, pred.K, T, pred.images)


def _joint_side(pred: BlockPrediction) -> BlockPrediction:
    """The side's views in another frame J = S pred-frame (scale 1.3, rotated, shifted): exact."""
    s, R, t = 1.3, rot_z(0.7), np.array([5.0, -2.0, 0.3])
    T = pred.T_block_cam[SIDE[0]:SIDE[1]].copy()
    T[:, :3, :3] = R @ T[:, :3, :3]
    T[:, :3, 3] = s * T[:, :3, 3] @ R.T + t
    sl = slice(*SIDE)
    return BlockPrediction(s * pred.depth[sl], pred.conf[sl], pred.K[sl], T, pred.images[sl])


def _cfg(preset: str = "paper", **overrides):
    """The preset at this test's tiny size: overlap validation sampled at every pixel (>= 100 matches)."""
    return load_config(preset, overrides={"repair.overlap_stride_px": 1, **overrides})


def _err(side: BlockPrediction, target: BlockPrediction, cfg) -> float:
    return float(attach(side, SIDE, target, BLOCK, cfg).mean_error_m)


def test_consistent_views_marks_abstained_panoramas_and_unapplied_candidates():
    cfg = _cfg().repair
    pred = _break(_rig_prediction(), [16, 18, 9])  # pano 4: two broken (abstains); pano 2: one (repairable)
    rep = repair_block(pred, list(range(32)), cfg)
    ok = consistent_views(rep, list(range(32)), repaired=True)
    assert not ok[16:20].any() and ok[:16].all() and ok[20:].all()  # the repaired view 9 counts as consistent
    unrepaired = consistent_views(rep, list(range(32)), repaired=False)
    assert not unrepaired[9] and not unrepaired[16:20].any() and unrepaired[[8, 10, 11]].all()


def test_inconsistent_target_views_no_longer_poison_the_attachment():
    exact = _rig_prediction()
    side = _joint_side(exact)
    target = _break(exact, [16, 18, 9])  # broken views inside the side's window
    ours = _cfg()
    ref = _cfg(**{"verify.attach_target": "unrepaired", "verify.attach_consistent_only": False})
    assert _err(side, block_target(exact, BLOCK, ours), ours) < 1e-6  # an exact block attaches exactly
    err_ref = _err(side, block_target(target, BLOCK, ref), ref)
    err_ours = _err(side, block_target(target, BLOCK, ours), ours)
    assert err_ref > 0.1, err_ref  # the reference averages the broken views into the residual
    assert err_ours < 1e-6, err_ours  # view 9 repaired, pano 4 left out
    repaired_only = _cfg(**{"verify.attach_consistent_only": False})
    assert err_ours < _err(side, block_target(target, BLOCK, repaired_only), repaired_only) < err_ref


def test_no_repair_attaches_to_unrepaired_poses():
    exact = _rig_prediction()
    target = _break(exact, [9])
    cfg = _cfg("no-repair")
    tgt = block_target(target, BLOCK, cfg)
    np.testing.assert_array_equal(tgt.T_block_cam, target.T_block_cam)  # detect only: poses unchanged
    assert np.isnan(tgt.conf[9]).all() and np.isfinite(tgt.conf[np.arange(32) != 9]).all()


def test_failed_attachment_round_trips_as_plain_json():
    v = LoopVerification(3, 1, False, ("alignment_error_a", "attachment_failed"), None, math.inf, 0.12,
                         math.nan, 0.4, 0.8, {})
    back = LoopVerification.from_json(json.loads(json.dumps(v.to_json(), allow_nan=False)))
    assert back.err_a_m == math.inf and math.isnan(back.scale) and back.err_b_m == 0.12
    assert back.reasons == v.reasons and back.Z is None


def test_pano_separation_is_the_joint_distance_of_the_two_panoramas_in_block_units():
    from rigor.geometry.sim3 import Sim3
    from rigor.method.loops.jobs import LoopJob
    from rigor.method.loops.retrieval import LoopCandidate
    from rigor.method.loops.verify import pano_separation

    joint = _rig_prediction()  # panorama p's centre is (0.4 p, 0.05 p^2, 1.5)
    cand = LoopCandidate(1, 6, 4, 24, 0, 0.9, (0.9, 0.9, 0.9, 0.9), "cyclic")
    job = LoopJob(cand, BLOCK, BLOCK, (0, 16), (16, 32))  # joint views in global order: view k is panorama k // 4
    d = math.hypot(0.4 * 5, 0.05 * (36 - 1))
    assert math.isclose(pano_separation(job, joint, None), d, rel_tol=1e-12)
    assert math.isclose(pano_separation(job, joint, Sim3(2.0, np.eye(3), np.zeros(3))), 2 * d, rel_tol=1e-12)
    outside = LoopJob(cand, BLOCK, BLOCK, (0, 16), (16, 24))  # panorama 6 not in the job
    assert math.isnan(pano_separation(outside, joint, None))
