"""The three backend Protocols and the data they exchange.

Shapes: N views per call, (H, W) the rendered view size, (h, w) the predictor's processed size.

| call | input | output |
|---|---|---|
| ``Predictor.predict(views, masks=None)`` | N ``ViewInput`` (+ (N,H,W) bool masks) | ``BlockPrediction``: depth (N,h,w) f32, conf (N,h,w) f32 >= 0, K (N,3,3) f64 at (h,w), T_block_cam (N,4,4) f64 camera-to-block, images (N,h,w,3) u8 |
| ``Descriptor.describe(images)`` | (N,H,W,3) u8 | (N,D) f32, rows L2-normalised |
| ``Masker.mask(views)`` | N ``ViewInput`` | (N,H,W) bool, True = suppress |

The block frame is arbitrary (a predictor chooses; DA3 uses a reference view); depth and poses share one
scale, approximately metres for a metric predictor.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from rigor.errors import PredictionError


@dataclass(frozen=True)
class ViewInput:
    """One rendered view handed to a backend."""

    image: np.ndarray  # (H, W, 3) uint8 RGB
    pano_index: int
    view_index: int
    timestamp_s: float
    gt_mask: np.ndarray | None = None  # (H, W) bool from a synthetic capture's ground truth, else None


@dataclass(frozen=True)
class BlockPrediction:
    """A predictor's output for one block (or one joint loop window)."""

    depth: np.ndarray  # (N, h, w) float32, z-depth
    conf: np.ndarray  # (N, h, w) float32, >= 0 (DA3's "minus one" already applied)
    K: np.ndarray  # (N, 3, 3) float64 at (h, w)
    T_block_cam: np.ndarray  # (N, 4, 4) float64, camera-to-block, rigid
    images: np.ndarray  # (N, h, w, 3) uint8, the processed RGB (point colours)
    info: dict = field(default_factory=dict)  # backend diagnostics (JSON-serialisable)

    @property
    def n_views(self) -> int:
        return int(self.depth.shape[0])

    def validate(self, n_expected: int) -> "BlockPrediction":
        """Raise :class:`PredictionError` unless shapes agree and values are finite/usable."""
        N = n_expected
        shapes = {"depth": self.depth.shape, "conf": self.conf.shape, "K": self.K.shape,
                  "T_block_cam": self.T_block_cam.shape, "images": self.images.shape}
        if (self.depth.ndim != 3 or self.depth.shape[0] != N or self.conf.shape != self.depth.shape
                or self.K.shape != (N, 3, 3) or self.T_block_cam.shape != (N, 4, 4)
                or self.images.shape[:3] != self.depth.shape):
            raise PredictionError(f"prediction shapes do not match {N} views: {shapes}")
        if not np.all(np.isfinite(self.K)) or not np.all(np.isfinite(self.T_block_cam)):
            raise PredictionError("prediction has non-finite intrinsics or poses")
        if np.isnan(self.depth).all() or not np.isfinite(self.depth).any():
            raise PredictionError("prediction depth is entirely NaN/inf")
        if not np.any(self.conf > 0):
            raise PredictionError("prediction confidence is empty (all zero)")
        if np.any(self.conf < 0):
            raise PredictionError("prediction confidence has negative values")
        return self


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
