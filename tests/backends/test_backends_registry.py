"""Registry: kind -> backend, lazy real backends (the defaults never import torch), clear errors."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from functools import partial
from pathlib import Path

import pytest

from rigor.backends import registry
from rigor.backends.maskers import NoneMasker, StaticMaskMasker
from rigor.config import load_config
from rigor.config.backends import DescriptorConfig, MaskerConfig
from rigor.config.stages import RenderConfig
from rigor.errors import BackendError
from rigor.io.capture import Capture, Panorama
from rigor.method.render import equirect_mask_to_views
from rigor.synthetic.capture_writer import synthesize_capture

# Run in a fresh interpreter: in a full test run an earlier test has usually imported torch already, which made
# an in-process check of sys.modules vacuous. Prints what was built and every module the interpreter loaded.
_BUILD_DEFAULTS = """
import json, sys
from rigor.backends import registry
from rigor.config import load_config
from rigor.io.readers import load_capture_json

cfg = load_config()
built = [registry.make_predictor(cfg, load_capture_json(sys.argv[1])), registry.make_descriptor(cfg.descriptor),
         registry.make_masker(cfg.masker), registry.make_masker(cfg.masker.model_copy(update={"kind": "none"}))]
print(json.dumps({"built": [type(b).__name__ for b in built], "modules": sorted(sys.modules)}))
"""


def test_weight_free_defaults_do_not_import_torch(tmp_path):
    cap = tmp_path / "cap"
    synthesize_capture(cap, n_panoramas=2, size=(64, 32), gt_vis_width=64)
    repo = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(repo), os.environ.get("PYTHONPATH")]))}
    res = subprocess.run([sys.executable, "-c", _BUILD_DEFAULTS, str(cap)], capture_output=True, text=True,
                         env=env, cwd=repo, timeout=120)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["built"] == ["SimulatedPredictor", "ClassicalDescriptor", "OracleMasker", "NoneMasker"]
    modules = set(out["modules"])
    assert "rigor.backends.classical" in modules and "cv2" in modules  # the list is the child's real modules
    heavy = sorted(m for m in modules if m.split(".")[0] in ("torch", "torchvision", "transformers"))
    assert heavy == [], f"building the weight-free defaults imported {heavy[:5]}"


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
