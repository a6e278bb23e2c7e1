import dataclasses

import cv2
import numpy as np

from rigor.config.capture_in import StitchConfig
from rigor.geometry.fisheye import FisheyeModel
from rigor.geometry.so3 import rot_x, rot_y, rot_z
from rigor.method.level import levelling_rotation, rotate_equirect
from rigor.method.stitch import R_S_CAM0, build_maps, stitch
from rigor.method.stitch_folded import _upsample, coarse_maps, stitch_levelled
from rigor.method.stitch_regions import (BAND_ROWS, BLACK, BLEND, COPY0, COPY1, MERGE_GAP_CELLS, _cell_max4,
                                         _cell_min4, _edges, band_columns, build_regions, classify_cells,
                                         stitch_regions)
from tests.bag_helpers import toy_rig

CFG8 = StitchConfig(width_px=512, coarse_step_deg=5.625)  # 8 px coarse cells, the full-size default's step


def _images(rig, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for lens in (rig.cam0.lens, rig.cam1.lens):
        noise = rng.integers(0, 255, (lens.size[1], lens.size[0], 3), dtype=np.uint8)
        out.append(cv2.normalize(cv2.GaussianBlur(noise, (0, 0), 2.5), None, 0, 255, cv2.NORM_MINMAX))
    return out


def _tilt(yaw_deg: float = 0.0) -> np.ndarray:
    """R_S_P of a handheld tilt (12° and -8°), turned by ``yaw_deg`` about the vertical."""
    R_P_cam0 = levelling_rotation(rot_x(np.radians(12.0)) @ rot_z(np.radians(-8.0)) @ np.array([0.0, 1.0, 0.0]))
    return R_S_CAM0 @ R_P_cam0.T @ rot_y(np.radians(yaw_deg))


def _mask(rig):
    w, h = rig.cam0.lens.size
    m = np.zeros((h, w), np.uint8)
    cv2.rectangle(m, (w // 2 - 12, h // 2 + 10), (w // 2 + 12, h - 1), 255, -1)  # a stick below the lens centre
    return m


def test_regions_give_the_folded_pixels_seam_and_poles_included():
    rig = toy_rig(148, 144)
    imgs, masks = _images(rig), (_mask(rig), None)
    for cfg in (CFG8, StitchConfig(width_px=256)):  # 8 px cells and 1 px (every pixel a cell)
        rs = build_regions(rig, cfg, masks)
        for R in (np.eye(3), _tilt(), _tilt(90.0)):  # yaw 90°: the overlap band crosses the ±180° seam
            got = stitch_regions(rs, *imgs, R).astype(np.int16)
            want = stitch_levelled(rs.fs, *imgs, R).astype(np.int16)
            d = np.abs(got - want)
            assert d.max() <= 1 and d.mean() < 0.01  # the same ops on the same maps, sub-blocks upsampled
            cls = classify_cells(rs, coarse_maps(rs.fs, R))
            assert {COPY0, COPY1, BLEND} <= set(np.unique(cls).tolist())
    seam = band_columns(cls, cls.shape[0] // 2)[[0, -1]]  # the equator's first and last cell columns
    assert (seam == BLEND).all()  # yaw 90°: the overlap sits on the seam and is blended on both sides


def _folded_weights(rs, R):
    """The folded path's per-pixel blend weight (H, W) of each camera (remapped weight channel x trust)."""
    out = []
    for q, (uv, trust) in zip(rs.fs.q, coarse_maps(rs.fs, R)):
        m1, m2 = cv2.convertMaps(_upsample(rs.fs, uv), None, cv2.CV_16SC2)
        w = cv2.remap(q, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT).astype(np.float32)
        out.append(w * _upsample(rs.fs, trust))
    return out


def test_a_copied_cell_has_one_camera_only():
    # what the classification claims, checked pixel by pixel against the folded path's weights
    rig = toy_rig(148, 144)
    rs = build_regions(rig, CFG8, (_mask(rig), None))
    for R in (_tilt(), _tilt(90.0)):
        cls = classify_cells(rs, coarse_maps(rs.fs, R))
        W, H = rs.size
        ys, xs = _edges(cls.shape[0], rs.fs.step, H), _edges(cls.shape[1], rs.fs.step, W)
        rows = np.searchsorted(ys, np.arange(H), side="right") - 1
        cols = np.searchsorted(xs, np.arange(W), side="right") - 1
        pix = cls[rows[:, None], cols[None, :]]
        w0, w1 = _folded_weights(rs, R)
        for k, (mine, other) in ((COPY0, (w0, w1)), (COPY1, (w1, w0))):
            at = pix == k
            assert at.mean() > 0.25
            assert mine[at].min() > 0 and other[at].max() == 0
        assert 0.05 < (pix == BLEND).mean() < 0.45  # the overlap band and the mask's edge, not the whole sphere


def test_regions_agree_with_the_exact_two_pass_path():
    rig = toy_rig(148, 144)
    imgs = _images(rig)
    cfg = StitchConfig(width_px=256)
    maps = build_maps(rig, cfg)
    for R in (np.eye(3), _tilt()):
        two = rotate_equirect(stitch(maps, *imgs), R).astype(np.float32)
        for step_deg, tol in ((1.0, 1.5), (11.25, 4.0)):  # 1 px (exact maps) and 8 px on this 256 px equirect
            got = stitch_regions(build_regions(rig, cfg.model_copy(update={"coarse_step_deg": step_deg})),
                                 *imgs, R).astype(np.float32)
            assert np.abs(got - two).mean() < tol  # 0-255, fine noise; one bilinear interpolation less
    wrong = stitch_regions(build_regions(rig, cfg), *imgs, np.eye(3)).astype(np.float32)
    assert np.abs(wrong - two).mean() > 10.0  # the levelling is really applied


def test_device_mask_pixels_are_not_taken_and_out_is_written():
    rig = toy_rig(148, 144)
    imgs = _images(rig)
    mask = np.zeros((144, 148), np.uint8)
    mask[:, :74] = 255  # half of cam0 is device
    imgs[0][:, :74] = 255  # painted white: none of it may show
    rs = build_regions(rig, CFG8, (mask, None))
    out = np.zeros((256, 512, 3), np.uint8)
    assert stitch_regions(rs, *imgs, _tilt(), out=out) is out
    assert (out == 255).all(axis=2).mean() < 0.002
    grey = stitch_regions(rs, imgs[0] * 0 + 128, imgs[1], _tilt())
    assert np.abs(out.astype(float) - grey.astype(float)).mean() > 1.0  # cam0's unmasked half is used


def test_an_eucm_rig_with_uncovered_cells():
    # a narrower EUCM lens leaves cells no camera sees: those are black, the rest as the folded path
    rig = toy_rig(148, 144)
    lens = FisheyeModel("eucm", (0.6, 1.1, 45.0, 45.0, 73.9, 71.2), (), (148, 144))
    rig = dataclasses.replace(rig, cam0=dataclasses.replace(rig.cam0, lens=lens),
                              cam1=dataclasses.replace(rig.cam1, lens=lens))
    imgs = [np.full((144, 148, 3), 200, np.uint8), np.full((144, 148, 3), 90, np.uint8)]
    rs = build_regions(rig, CFG8, (_mask(rig), None))
    got = stitch_regions(rs, *imgs, _tilt())
    assert np.abs(got.astype(np.int16) - stitch_levelled(rs.fs, *imgs, _tilt()).astype(np.int16)).max() <= 1
    cls = classify_cells(rs, coarse_maps(rs.fs, _tilt()))
    W, H = rs.size
    ys, xs = _edges(cls.shape[0], rs.fs.step, H), _edges(cls.shape[1], rs.fs.step, W)
    black = [(i, j) for i, j in zip(*np.nonzero(cls == BLACK)) if ys[i + 1] > ys[i] and xs[j + 1] > xs[j]]
    assert len(black) > 0.01 * cls.size
    for i, j in black[::7]:
        assert got[ys[i]:ys[i + 1], xs[j]:xs[j + 1]].max() == 0


def test_cell_corner_min_and_max_are_the_four_corners():
    # the 2x2 erosion / dilation (cropped) against the four shifted corner arrays, one and two channels
    a = np.random.default_rng(3).normal(size=(7, 9, 2)).astype(np.float32)
    for x in (a, np.ascontiguousarray(a[..., 0]), (a[..., 1] > 0).astype(np.uint8)):
        corners = np.stack([x[:-1, :-1], x[:-1, 1:], x[1:, :-1], x[1:, 1:]])
        np.testing.assert_array_equal(_cell_min4(x), corners.min(axis=0))
        np.testing.assert_array_equal(_cell_max4(x), corners.max(axis=0))


def test_band_columns_blend_short_gaps_between_blended_runs_only():
    g = MERGE_GAP_CELLS
    row = [COPY1] * 3 + [BLEND] * 2 + [COPY0] * g + [BLEND] + [COPY0] * (g + 1) + [BLEND] + [BLACK] * 2 + [COPY1] * 2
    cls = np.tile(np.array(row, np.int8), (BAND_ROWS, 1))
    cls[1, -1] = COPY0  # one cell of the last column disagrees: that column is blended
    want = list(row)
    want[5:5 + g] = [BLEND] * g  # the short copied run between two blended ones
    want[-1] = BLEND
    assert band_columns(cls, 0).tolist() == want  # the longer run, the edge runs and the black run before a copy stay
