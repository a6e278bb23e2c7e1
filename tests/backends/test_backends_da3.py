"""DA3Predictor with a random-weight da3-small checkpoint saved to tmp (offline, CPU, tiny views)."""
from __future__ import annotations

import copy
import json
import time

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("depth_anything_3")

from da3_checkpoint import save_checkpoint  # noqa: E402

from rigor.backends.da3 import DA3Predictor, build_network, extrinsics_to_block, resize_masks  # noqa: E402
from rigor.backends.protocols import Predictor, ViewInput  # noqa: E402
from rigor.config.backends import DA3Config  # noqa: E402
from rigor.errors import BackendError, WeightsMissingError  # noqa: E402
from rigor.geometry.camera import backproject_depth  # noqa: E402
from rigor.geometry.poses import w2c_to_c2w  # noqa: E402

H, W, RES = 56, 84, 84  # 56x84 stays 56x84 at process_res 84 (both multiples of 14)


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    torch.manual_seed(0)
    return save_checkpoint(build_network("da3-small"), tmp_path_factory.mktemp("da3") / "small")


@pytest.fixture(scope="module")
def predictor(ckpt):
    return DA3Predictor(DA3Config(weights=str(ckpt), process_res=RES, device="cpu"))


def _views(n, seed=0):
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    return [ViewInput(np.roll(base, 3 * i, axis=1), pano_index=i // 4, view_index=i % 4, timestamp_s=float(i))
            for i in range(n)]


def test_predict_shapes_conf_and_first_view_frame(predictor):
    pred = predictor.predict(_views(4))
    assert isinstance(predictor, Predictor)
    assert pred.depth.shape == (4, H, W) and pred.depth.dtype == np.float32
    assert pred.conf.shape == (4, H, W) and pred.conf.min() >= 0.0
    assert pred.K.shape == (4, 3, 3) and pred.K.dtype == np.float64
    assert pred.images.shape == (4, H, W, 3) and pred.images.dtype == np.uint8
    assert np.all(np.isfinite(pred.depth))
    np.testing.assert_allclose(pred.T_block_cam[0], np.eye(4), atol=1e-9)
    R = pred.T_block_cam[:, :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-9)
    assert pred.info["processed_hw"] == [H, W] and pred.info["is_metric"] is False
    assert predictor.identity["sha256"]["model.safetensors"] and predictor.identity["dtype"] == "float32"


def test_processed_resolution_follows_upper_bound_resize(predictor, ckpt):
    p = copy.copy(predictor)  # same loaded network, another process_res (saves a reload)
    p.cfg = DA3Config(weights=str(ckpt), process_res=70, device="cpu")
    pred = p.predict(_views(2))  # 84x56 -> longest side 70 -> 70x47 -> nearest multiples of 14: 70x42
    assert pred.depth.shape == (2, 42, 70) and pred.images.shape == (2, 42, 70, 3)


def test_masks_zero_conf_after_inference_not_rgb(predictor):
    views = _views(3)
    masks = np.zeros((3, H, W), bool)
    masks[1, :, : W // 2] = True
    plain = predictor.predict(views)
    masked = predictor.predict(views, masks=masks)
    assert np.all(masked.conf[1, :, : W // 2] == 0.0)
    np.testing.assert_array_equal(masked.images, plain.images)  # the RGB was not touched
    np.testing.assert_allclose(masked.depth, plain.depth, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(masked.conf[0], plain.conf[0], rtol=1e-5, atol=1e-6)
    with pytest.raises(BackendError, match="masks must be"):
        predictor.predict(views, masks=masks[:2])


def test_resize_masks_nearest():
    m = np.zeros((1, 4, 6), bool)
    m[0, :2] = True
    r = resize_masks(m, 2, 3)
    np.testing.assert_array_equal(r[0], [[True] * 3, [False] * 3])


def test_conventions_match_da3_unprojection(predictor):
    """Our back-projection of DA3's own outputs (w2c -> c2w) equals DA3's unproject_depth."""
    from depth_anything_3.utils.geometry import unproject_depth

    views = _views(3, seed=1)
    x, _, _ = predictor._pre([v.image for v in views], None, None, RES, "upper_bound_resize",
                             num_workers=1, sequential=True, desc=None)
    with torch.inference_mode():
        raw = predictor.net(x[None].float(), None, None, [], False, False, "first")
    depth, K = raw["depth"][0].float(), raw["intrinsics"][0].float()
    E = raw["extrinsics"][0].float().numpy()  # (N, 3, 4) world-to-camera
    c2w = w2c_to_c2w(E)
    theirs = unproject_depth(depth[None, ..., None].double(), K[None].double(),
                             torch.from_numpy(c2w)[None])[0].numpy()
    for i in range(3):
        ours = backproject_depth(depth[i].double().numpy(), K[i].double().numpy(), c2w[i])
        np.testing.assert_allclose(ours, theirs[i], rtol=1e-6, atol=1e-6 * np.abs(ours).max())
    # and our block poses are DA3's poses re-anchored at view 0: T_block_cam = inv(c2w_0) c2w_i
    T = extrinsics_to_block(E)
    np.testing.assert_allclose(T, np.linalg.inv(c2w[0]) @ c2w, atol=1e-5)


def test_missing_key_is_a_clear_error(tmp_path, ckpt):
    from safetensors.torch import load_file, save_file

    sd = load_file(str(ckpt / "model.safetensors"))
    dropped = "model.backbone.pretrained.cls_token"
    del sd[dropped]
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "config.json").write_text((ckpt / "config.json").read_text())
    save_file({k: v.contiguous() for k, v in sd.items()}, str(bad / "model.safetensors"))
    with pytest.raises(WeightsMissingError, match="missing key.*backbone.pretrained.cls_token"):
        DA3Predictor(DA3Config(weights=str(bad), process_res=RES, device="cpu"))


def test_absent_weights_fail_fast_with_the_doctor_message(tmp_path):
    t0 = time.perf_counter()
    with pytest.raises(WeightsMissingError, match=r"model\.safetensors \(sha256 8ebe871a") as exc:
        DA3Predictor(DA3Config(weights=str(tmp_path / "nowhere")))
    assert "predictor.da3.weights" in str(exc.value) and "DA3NESTED-GIANT-LARGE-1.1" in str(exc.value)
    with pytest.raises(WeightsMissingError, match="no path is configured"):
        DA3Predictor(DA3Config())
    assert time.perf_counter() - t0 < 1.0


def test_poseless_preset_is_refused(tmp_path):
    d = tmp_path / "mono"
    d.mkdir()
    (d / "config.json").write_text(json.dumps({"model_name": "da3mono-large"}))
    (d / "model.safetensors").write_bytes(b"")
    with pytest.raises(BackendError, match="predicts no camera poses"):
        DA3Predictor(DA3Config(weights=str(d)))


def test_extrinsics_to_block_closed_form():
    rng = np.random.default_rng(3)
    from scipy.spatial.transform import Rotation

    c2w = np.tile(np.eye(4), (3, 1, 1))
    c2w[:, :3, :3] = Rotation.random(3, random_state=4).as_matrix()
    c2w[:, :3, 3] = rng.normal(size=(3, 3))
    w2c = np.linalg.inv(c2w)[:, :3, :]
    T = extrinsics_to_block(w2c)
    np.testing.assert_allclose(T[0], np.eye(4), atol=1e-12)
    np.testing.assert_allclose(T[2], np.linalg.inv(c2w[0]) @ c2w[2], atol=1e-12)


def test_rigor_never_imports_evo_or_the_da3_api():
    """evo is GPL and only reachable through depth_anything_3.api; our loader builds the net without it."""
    import subprocess
    import sys

    code = ("import sys; from rigor.backends.da3 import build_network; build_network('da3-small'); "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('evo', 'moviepy', 'pycolmap') "
            "or m == 'depth_anything_3.api']; print(bad); sys.exit(1 if bad else 0)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
