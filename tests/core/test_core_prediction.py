"""rigor.core.prediction.BlockPrediction: view selection with replaced poses, confidence masking at the view
resolution (nearest resize, RGB and depth untouched, input never modified), and validation errors."""
from __future__ import annotations

import numpy as np
import pytest

from rigor.core.prediction import BlockPrediction
from rigor.errors import PredictionError

N, H, W = 3, 4, 6  # views, prediction rows, prediction columns


def _prediction(seed: int = 0) -> BlockPrediction:
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (N, 1, 1))
    T[:, :3, 3] = rng.normal(size=(N, 3))
    K = np.tile(np.array([[5.0, 0, 2.5], [0, 5.0, 1.5], [0, 0, 1]]), (N, 1, 1))
    return BlockPrediction(depth=rng.uniform(1, 4, (N, H, W)).astype(np.float32),
                           conf=rng.uniform(0.5, 2, (N, H, W)).astype(np.float32), K=K, T_block_cam=T,
                           images=rng.integers(0, 256, (N, H, W, 3), dtype=np.uint8), info={"backend": "test"})


def test_views_selects_every_array_and_keeps_info():
    p = _prediction()
    for idx in (np.array([2, 0]), slice(1, 3)):
        sub = p.views(idx)
        ref = np.arange(N)[idx]
        assert sub.n_views == len(ref) and sub.info == p.info
        for name in ("depth", "conf", "K", "T_block_cam", "images"):
            np.testing.assert_array_equal(getattr(sub, name), getattr(p, name)[ref])


def test_views_with_replaced_poses_takes_them_over_all_views():
    p = _prediction()
    T_new = p.T_block_cam.copy()
    T_new[:, :3, 3] += np.array([10.0, 0.0, 0.0])
    sub = p.views(np.array([1, 2]), T_block_cam=T_new)
    np.testing.assert_array_equal(sub.T_block_cam, T_new[[1, 2]])
    np.testing.assert_array_equal(sub.depth, p.depth[[1, 2]])
    assert not np.array_equal(p.T_block_cam, T_new)  # the original keeps its poses


def test_with_masks_at_twice_the_resolution_zeroes_conf_only():
    p = _prediction()
    small = np.zeros((N, H, W), bool)
    small[0, 1:3, 2:5] = True
    small[2, :, 0] = True
    big = np.repeat(np.repeat(small, 2, axis=1), 2, axis=2)  # constant 2 x 2 blocks: any nearest rule agrees
    conf_before = p.conf.copy()
    m = p.with_masks(big)
    np.testing.assert_array_equal(m.conf, np.where(small, 0.0, p.conf))
    np.testing.assert_array_equal(p.conf, conf_before)  # input never modified
    for name in ("depth", "K", "T_block_cam", "images"):
        np.testing.assert_array_equal(getattr(m, name), getattr(p, name))  # RGB and depth are never masked
    assert m.info == p.info


def test_with_masks_at_the_prediction_resolution_and_empty_masks():
    p = _prediction()
    mask = np.zeros((N, H, W), bool)
    assert p.with_masks(None) is p and p.with_masks(mask) is p
    mask[1, 0, 0] = True
    m = p.with_masks(mask)
    assert m.conf[1, 0, 0] == 0.0 and np.count_nonzero(m.conf == 0) == 1


def test_validate_accepts_a_good_prediction():
    p = _prediction()
    assert p.validate(N) is p


@pytest.mark.parametrize("problem,match", [
    ("count", "do not match 4 views"), ("conf_shape", "do not match"), ("K_nan", "non-finite intrinsics"),
    ("T_inf", "non-finite intrinsics or poses"), ("depth_nan", "entirely NaN"), ("conf_zero", "empty"),
    ("conf_negative", "negative")])
def test_validate_refuses_unusable_predictions(problem, match):
    p = _prediction()
    n = 4 if problem == "count" else N
    arrays = {k: getattr(p, k).copy() for k in ("depth", "conf", "K", "T_block_cam", "images")}
    if problem == "conf_shape":
        arrays["conf"] = arrays["conf"][:, :, :-1]
    elif problem == "K_nan":
        arrays["K"][1, 0, 0] = np.nan
    elif problem == "T_inf":
        arrays["T_block_cam"][2, 0, 3] = np.inf
    elif problem == "depth_nan":
        arrays["depth"][:] = np.nan
    elif problem == "conf_zero":
        arrays["conf"][:] = 0.0
    elif problem == "conf_negative":
        arrays["conf"][0, 0, 0] = -0.1
    with pytest.raises(PredictionError, match=match):
        BlockPrediction(**arrays).validate(n)
