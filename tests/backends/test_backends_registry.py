"""Registry: kind -> backend, lazy real backends, clear errors."""
from __future__ import annotations

import sys
from functools import partial

import pytest

from rigor.backends import registry
from rigor.backends.classical import ClassicalDescriptor
from rigor.backends.maskers import NoneMasker, OracleMasker, StaticMaskMasker
from rigor.config import load_config
from rigor.config.backends import DescriptorConfig, MaskerConfig
from rigor.config.stages import RenderConfig
from rigor.errors import BackendError
from rigor.io.capture import Capture, Panorama
from rigor.method.render import equirect_mask_to_views


def test_weight_free_defaults_do_not_import_torch():
    before = "torch" in sys.modules
    assert isinstance(registry.make_descriptor(DescriptorConfig()), ClassicalDescriptor)
    assert isinstance(registry.make_masker(MaskerConfig(kind="none")), NoneMasker)
    assert isinstance(registry.make_masker(MaskerConfig()), OracleMasker)
    if not before:
        assert "torch" not in sys.modules


def test_simulated_predictor_needs_ground_truth(tmp_path):
    cap = Capture(root=str(tmp_path), equirect_size=(64, 32),
                  panoramas=(Panorama(index=0, timestamp_s=0.0, file="a.png"),))
    with pytest.raises(BackendError, match="synthetic captures with ground truth"):
        registry.make_predictor(load_config("paper"), cap)


def test_static_mask_wraps_the_inner_masker(tmp_path):
    import cv2
    import numpy as np

    path = tmp_path / "m.png"
    cv2.imwrite(str(path), np.zeros((32, 64), np.uint8))
    project = partial(equirect_mask_to_views, cfg=RenderConfig(width_px=32, height_px=16))
    m = registry.make_masker(MaskerConfig(kind="none", static_mask=str(path)), project)
    assert m.views_mask.shape == (4, 16, 32)
    with pytest.raises(BackendError, match="needs the view projection"):
        registry.make_masker(MaskerConfig(kind="none", static_mask=str(path)))
    assert isinstance(m, StaticMaskMasker) and isinstance(m.inner, NoneMasker)


def test_missing_real_backend_module_is_a_backend_error(monkeypatch):
    import importlib

    real = importlib.import_module

    def fake(name, *a, **k):
        if name.startswith("rigor.backends.salad"):
            raise ImportError("No module named 'rigor.backends.salad'")
        return real(name, *a, **k)

    monkeypatch.setattr(importlib, "import_module", fake)
    with pytest.raises(BackendError, match="salad"):
        registry.make_descriptor(DescriptorConfig(kind="salad"))
