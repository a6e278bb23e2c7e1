"""Maskers: shapes (N, H, W) bool, True = suppress; oracle, none, hog, static device mask."""
from __future__ import annotations

from functools import partial

import cv2
import numpy as np
import pytest

from rigor.backends.maskers import HogPersonMasker, NoneMasker, OracleMasker, StaticMaskMasker, hog_available
from rigor.backends.protocols import Masker, ViewInput
from rigor.config.stages import RenderConfig
from rigor.errors import BackendError
from rigor.method.render import equirect_mask_to_views

RENDER = RenderConfig(width_px=48, height_px=32)
PROJECT = partial(equirect_mask_to_views, cfg=RENDER)


def _views(n=3, gt=True):
    rng = np.random.default_rng(0)
    out = []
    for i in range(n):
        m = rng.random((32, 48)) < 0.2 if gt else None
        out.append(ViewInput(rng.integers(0, 255, (32, 48, 3), dtype=np.uint8), i // 4, i % 4, float(i), m))
    return out


def test_none_and_oracle():
    vs = _views(5)
    none = NoneMasker().mask(vs)
    assert none.shape == (5, 32, 48) and none.dtype == bool and not none.any()
    oracle = OracleMasker().mask(vs)
    np.testing.assert_array_equal(oracle, np.stack([v.gt_mask for v in vs]))
    for m in (NoneMasker(), OracleMasker()):
        assert isinstance(m, Masker) and m.identity["kind"]


def test_oracle_without_ground_truth_is_an_error():
    with pytest.raises(BackendError, match="oracle"):
        OracleMasker().mask(_views(2, gt=False))


def test_static_mask_is_ored_per_view(tmp_path):
    eq = np.zeros((64, 128), np.uint8)
    eq[40:, :] = 255  # below 22.5° (e.g. the operator) is suppressed: every view's bottom row
    path = tmp_path / "device.png"
    cv2.imwrite(str(path), eq)
    m = StaticMaskMasker(OracleMasker(), path, PROJECT)
    vs = _views(4)
    out = m.mask(vs)
    assert out.shape == (4, 32, 48)
    assert out[:, -1].all() and not m.views_mask[:, 0].any()  # bottom rows suppressed, top row free
    assert np.all(out >= np.stack([v.gt_mask for v in vs]))  # inner mask kept
    assert m.identity["inner"]["kind"] == "oracle" and len(m.identity["mask_sha256"]) == 64


def test_static_mask_must_be_readable_and_2to1(tmp_path):
    with pytest.raises(BackendError, match="cannot read"):
        StaticMaskMasker(NoneMasker(), tmp_path / "missing.png", PROJECT)
    cv2.imwrite(str(tmp_path / "sq.png"), np.zeros((32, 32), np.uint8))
    with pytest.raises(BackendError, match="2:1"):
        StaticMaskMasker(NoneMasker(), tmp_path / "sq.png", PROJECT)


def test_pinned_opencv_has_the_hog_people_detector():
    assert hog_available()


def test_hog_missing_is_a_clear_error(monkeypatch):
    import rigor.backends.maskers as maskers

    monkeypatch.setattr(maskers, "hog_available", lambda: False)
    with pytest.raises(BackendError, match="HOG"):
        HogPersonMasker()


def test_hog_shapes_and_empty_scene():
    out = HogPersonMasker().mask([ViewInput(np.full((64, 96, 3), 128, np.uint8), 0, 0, 0.0)])
    assert out.shape == (1, 64, 96) and out.dtype == bool and not out.any()
