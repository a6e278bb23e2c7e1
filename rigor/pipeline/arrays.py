"""Conversions between stage results and the arrays/attrs the artifact store keeps."""
from __future__ import annotations

import numpy as np

from rigor.core.prediction import BlockPrediction


def prediction_to_arrays(pred: BlockPrediction) -> tuple[dict, dict]:
    """Arrays and attrs of a prediction for the store: depth, conf (N, h, w) float32, K (N, 3, 3) and
    T_block_cam (N, 4, 4) float64, images (N, h, w, 3) uint8; attrs ``{"info": pred.info}`` (JSON)."""
    arrays = {"depth": pred.depth.astype(np.float32), "conf": pred.conf.astype(np.float32),
              "K": pred.K.astype(np.float64), "T_block_cam": pred.T_block_cam.astype(np.float64),
              "images": pred.images.astype(np.uint8)}
    return arrays, {"info": pred.info}


def prediction_from_arrays(arrays: dict, attrs: dict) -> BlockPrediction:
    """The :class:`BlockPrediction` of :func:`prediction_to_arrays`' arrays and attrs."""
    return BlockPrediction(depth=arrays["depth"], conf=arrays["conf"], K=arrays["K"],
                           T_block_cam=arrays["T_block_cam"], images=arrays["images"],
                           info=dict(attrs.get("info", {})))
