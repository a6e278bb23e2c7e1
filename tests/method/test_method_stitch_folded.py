import cv2
import numpy as np

from rigor.config.capture_in import StitchConfig
from rigor.geometry.so3 import rot_x, rot_z
from rigor.method.level import levelling_rotation, rotate_equirect
from rigor.method.stitch import R_S_CAM0, build_maps, stitch
from rigor.method.stitch_folded import _upsample, build_folded, coarse_maps, stitch_levelled
from tests.bag_helpers import toy_rig


def _images(rig, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for lens in (rig.cam0.lens, rig.cam1.lens):
        noise = rng.integers(0, 255, (lens.size[1], lens.size[0], 3), dtype=np.uint8)
        out.append(cv2.normalize(cv2.GaussianBlur(noise, (0, 0), 2.5), None, 0, 255, cv2.NORM_MINMAX))
    return out


def _tilt() -> np.ndarray:
    """R_S_P of a handheld tilt (12° and -8°)."""
    R_P_cam0 = levelling_rotation(rot_x(np.radians(12.0)) @ rot_z(np.radians(-8.0)) @ np.array([0.0, 1.0, 0.0]))
    return R_S_CAM0 @ R_P_cam0.T


def test_coarse_maps_match_the_exact_maps_where_they_are_used():
    rig, R = toy_rig(148, 144), _tilt()
    cfg = StitchConfig(width_px=512, coarse_step_deg=5.625)  # 8 px, the full-size default's step
    fine, coarse = build_folded(rig, cfg.model_copy(update={"coarse_step_deg": 1e-6})), build_folded(rig, cfg)
    for (uv1, t1), (uv8, t8) in zip(coarse_maps(fine, R), coarse_maps(coarse, R)):
        used = _upsample(coarse, t8) > 0
        err = np.linalg.norm(_upsample(coarse, uv8) - _upsample(fine, uv1), axis=-1)[used]
        assert used.mean() > 0.4  # each lens is trusted over about half the sphere (and its margin)
        assert err.mean() < 0.05 and err.max() < 0.5  # fisheye pixels; seam columns and poles included


def test_folded_agrees_with_the_two_pass_path():
    rig = toy_rig(148, 144)
    imgs = _images(rig)
    cfg = StitchConfig(width_px=256)
    maps = build_maps(rig, cfg)
    for R in (np.eye(3), _tilt()):
        two = rotate_equirect(stitch(maps, *imgs), R).astype(np.float32)
        for step_deg, tol in ((1.0, 1.5), (5.625, 4.0)):  # 1 px (exact maps) and 4 px on this 256 px equirect
            fold = stitch_levelled(build_folded(rig, cfg.model_copy(update={"coarse_step_deg": step_deg})),
                                   *imgs, R).astype(np.float32)
            assert fold.shape == two.shape
            assert np.abs(fold - two).mean() < tol  # 0-255, fine noise; one bilinear interpolation less
    wrong = stitch_levelled(build_folded(rig, cfg), *imgs, np.eye(3)).astype(np.float32)
    assert np.abs(wrong - two).mean() > 10.0  # the levelling is really applied


def test_nothing_of_cam0_leaks_behind_it():
    # cam0 white, cam1 black: the direction behind cam0 (its antipode, where neighbouring coarse samples land
    # on opposite sides of its image) and everything cam1 alone sees must stay black
    rig = toy_rig(148, 144)
    white = np.full((144, 148, 3), 255, np.uint8)
    black = np.zeros_like(white)
    cfg = StitchConfig(width_px=256, coarse_step_deg=11.25)  # 8 px coarse cells
    fold = stitch_levelled(build_folded(rig, cfg), white, black, np.eye(3))[..., 0]
    maps = build_maps(rig, cfg)
    kernel = np.ones((5, 5), np.uint8)  # the exact maps' edge is per pixel, the folded one bilinear: 2 px apart
    cam1_only = cv2.erode(((maps.w1 > 0) & (maps.w0 == 0)).astype(np.uint8), kernel) > 0
    cam0_only = cv2.erode(((maps.w0 > 0) & (maps.w1 == 0)).astype(np.uint8), kernel) > 0
    assert cam1_only.mean() > 0.3 and cam0_only.mean() > 0.3
    assert fold[cam1_only].max() == 0
    assert fold[cam0_only].min() > 250


def test_device_mask_pixels_are_not_taken():
    rig = toy_rig(148, 144)
    imgs = _images(rig)
    mask = np.zeros((144, 148), np.uint8)
    mask[:, :74] = 255  # half of cam0 is device
    imgs[0][:, :74] = 255  # painted white: none of it may show
    cfg = StitchConfig(width_px=256)
    fold = stitch_levelled(build_folded(rig, cfg, (mask, None)), *imgs, np.eye(3))
    clean = stitch_levelled(build_folded(rig, cfg, (mask, None)), imgs[0] * 0 + 128, imgs[1], np.eye(3))
    assert (fold == 255).all(axis=2).mean() < 0.002
    out = np.zeros_like(fold)
    assert stitch_levelled(build_folded(rig, cfg, (mask, None)), *imgs, np.eye(3), out=out) is out
    np.testing.assert_array_equal(out, fold)  # written into the caller's array
    assert np.abs(fold.astype(float) - clean.astype(float)).mean() > 1.0  # cam0's unmasked half is used
