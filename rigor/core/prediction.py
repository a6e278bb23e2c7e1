"""The data a backend exchanges with the method: rendered views in, block predictions out.

Shapes: N views per call, (H, W) the rendered view size, (h, w) the predictor's processed size. The block
frame is arbitrary (a predictor chooses; DA3 uses a reference view); depth and poses share one scale,
approximately metres for a metric predictor. The Protocols that produce them: :mod:`rigor.backends.protocols`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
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

    def views(self, idx: np.ndarray | slice, T_block_cam: np.ndarray | None = None) -> "BlockPrediction":
        """Views ``idx`` of this prediction, optionally with replaced poses (``T_block_cam`` over all N views)."""
        T = self.T_block_cam if T_block_cam is None else T_block_cam
        return BlockPrediction(self.depth[idx], self.conf[idx], self.K[idx], T[idx], self.images[idx], self.info)

    def with_masks(self, masks: np.ndarray | None) -> "BlockPrediction":
        """Zero the confidence under ``masks`` (N, H, W) bool given at the view resolution (nearest resize to
        the prediction's (h, w)); the RGB is never masked (the authors' code)."""
        if masks is None or not masks.any():
            return self
        n, h, w = self.conf.shape
        conf = self.conf.copy()
        for i in range(n):
            m = masks[i]
            if m.shape != (h, w):
                m = cv2.resize(m.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)
            conf[i][m] = 0.0
        return BlockPrediction(self.depth, conf, self.K, self.T_block_cam, self.images, self.info)
