"""The three backend Protocols and the data they exchange.

Shapes: N views per call, (H, W) the rendered view size, (h, w) the predictor's processed size.

| call | input | output |
|---|---|---|
| ``Predictor.predict(views, masks=None)`` | N ``ViewInput`` (+ (N,H,W) bool masks) | ``BlockPrediction``: depth (N,h,w) f32, conf (N,h,w) f32 >= 0, K (N,3,3) f64 at (h,w), T_block_cam (N,4,4) f64 camera-to-block, images (N,h,w,3) u8 |
| ``Descriptor.describe(images)`` | (N,H,W,3) u8 | (N,D) f32, rows L2-normalised |
| ``Masker.mask(views)`` | N ``ViewInput`` | (N,H,W) bool, True = suppress |

The block frame is arbitrary (a predictor chooses; DA3 uses a reference view); depth and poses share one
scale, approximately metres for a metric predictor.

The data types live in :mod:`rigor.core.prediction` (the backends and the method both use them).
"""
from __future__ import annotations

from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from rigor.core.prediction import BlockPrediction, ViewInput


@runtime_checkable
class Predictor(Protocol):
    """Feed-forward multi-view geometry (DA3 or the simulator)."""

    @property
    def identity(self) -> dict:
        """JSON description that enters cache keys: kind, model, weights sha256, settings."""
        ...

    def predict(self, views: Sequence[ViewInput], masks: np.ndarray | None = None) -> BlockPrediction:
        """``masks`` (N, H, W) bool at the view size, True = suppress: zero the confidence there (the RGB
        handed to the network is never masked)."""
        ...


@runtime_checkable
class Descriptor(Protocol):
    """Global image descriptor for loop retrieval."""

    @property
    def identity(self) -> dict: ...

    def describe(self, images: np.ndarray) -> np.ndarray: ...


@runtime_checkable
class Masker(Protocol):
    """Dynamic-object (person) masks; True = suppress confidence there."""

    @property
    def identity(self) -> dict: ...

    def mask(self, views: Sequence[ViewInput]) -> np.ndarray: ...
