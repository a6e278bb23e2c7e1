"""Backend registry: config ``kind`` -> backend object (docs/architecture.md §4).

Real (weight-loading) backends are imported lazily, so the weight-free defaults work without torch or
transformers being imported, and a missing optional dependency is a clear :class:`BackendError`.
"""
from __future__ import annotations

import importlib
import logging
from typing import Callable

import numpy as np

from rigor.backends.protocols import Descriptor, Masker, Predictor
from rigor.config.backends import DescriptorConfig, MaskerConfig
from rigor.errors import BackendError
from rigor.io.capture import Capture

log = logging.getLogger(__name__)


def _load(module: str, name: str, what: str):
    try:
        return getattr(importlib.import_module(module), name)
    except ImportError as exc:
        raise BackendError(f"the {what} backend is unavailable ({exc}); install its dependencies or choose "
                           "a weight-free backend") from exc


def make_predictor(cfg, capture: Capture | None) -> Predictor:
    """The predictor of ``cfg.predictor.kind`` (``cfg``: RigorConfig): ``simulated`` needs a synthetic
    capture with ground truth; ``da3`` loads ``rigor.backends.da3.DA3Predictor``."""
    kind = cfg.predictor.kind
    if kind == "simulated":
        from rigor.synthetic.simulator import SimulatedPredictor

        pred = SimulatedPredictor(cfg.predictor.simulated, capture, cfg.render)
        log.warning("predictions are SIMULATED from ground truth (predictor.kind: simulated)")
        return pred
    if kind == "da3":
        return _load("rigor.backends.da3", "DA3Predictor", "da3")(cfg.predictor.da3)
    raise BackendError(f"unknown predictor kind {kind!r}; choose simulated or da3")


def make_descriptor(cfg: DescriptorConfig) -> Descriptor:
    """The descriptor of ``cfg.kind``: ``classical`` (weight-free) or ``salad`` (local checkpoint)."""
    if cfg.kind == "classical":
        from rigor.backends.classical import ClassicalDescriptor

        return ClassicalDescriptor(cfg.classical)
    if cfg.kind == "salad":
        return _load("rigor.backends.salad", "SaladDescriptor", "salad")(cfg.salad)
    raise BackendError(f"unknown descriptor kind {cfg.kind!r}; choose classical or salad")


def make_masker(cfg: MaskerConfig, project_mask: Callable[[np.ndarray], np.ndarray] | None = None) -> Masker:
    """The masker of ``cfg.kind``, OR-ed with ``cfg.static_mask`` (equirect PNG) when one is given;
    ``project_mask`` maps that equirect mask (H, W) bool to the four views (4, h, w) bool (required then)."""
    from rigor.backends import maskers

    if cfg.kind == "none":
        inner: Masker = maskers.NoneMasker()
    elif cfg.kind == "oracle":
        inner = maskers.OracleMasker()
    elif cfg.kind == "hog":
        inner = maskers.HogPersonMasker()
    elif cfg.kind == "grounded-sam":
        inner = _load("rigor.backends.grounded_sam", "GroundedSamMasker", "grounded-sam")(cfg.grounded_sam)
    else:
        raise BackendError(f"unknown masker kind {cfg.kind!r}; choose oracle, none, hog or grounded-sam")
    if cfg.static_mask:
        if project_mask is None:
            raise BackendError("a static mask needs the view projection (make_masker(cfg, project_mask))")
        return maskers.StaticMaskMasker(inner, cfg.static_mask, project_mask)
    return inner
