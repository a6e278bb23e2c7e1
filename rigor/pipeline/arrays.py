"""Conversions between stage results and the arrays/attrs the artifact store keeps."""
from __future__ import annotations

import cv2
import numpy as np

from rigor.backends.protocols import BlockPrediction


def prediction_to_arrays(pred: BlockPrediction) -> tuple[dict, dict]:
    arrays = {"depth": pred.depth.astype(np.float32), "conf": pred.conf.astype(np.float32),
              "K": pred.K.astype(np.float64), "T_block_cam": pred.T_block_cam.astype(np.float64),
              "images": pred.images.astype(np.uint8)}
    return arrays, {"info": pred.info}


def prediction_from_arrays(arrays: dict, attrs: dict) -> BlockPrediction:
    return BlockPrediction(depth=arrays["depth"], conf=arrays["conf"], K=arrays["K"],
                           T_block_cam=arrays["T_block_cam"], images=arrays["images"],
                           info=dict(attrs.get("info", {})))


def apply_masks(pred: BlockPrediction, masks: np.ndarray) -> BlockPrediction:
    """Zero the confidence under masks (N, H, W) bool given at the view resolution (nearest resize to the
    prediction's (h, w)); the RGB is never masked (reference §3)."""
    if masks is None or not masks.any():
        return pred
    n, h, w = pred.conf.shape
    conf = pred.conf.copy()
    for i in range(n):
        m = masks[i]
        if m.shape != (h, w):
            m = cv2.resize(m.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)
        conf[i][m] = 0.0
    return BlockPrediction(pred.depth, conf, pred.K, pred.T_block_cam, pred.images, pred.info)


def slice_prediction(pred: BlockPrediction, idx: np.ndarray | slice, T: np.ndarray | None = None) -> BlockPrediction:
    """Views ``idx`` of a prediction (optionally with replaced poses)."""
    return BlockPrediction(pred.depth[idx], pred.conf[idx], pred.K[idx],
                           (pred.T_block_cam if T is None else T)[idx], pred.images[idx], pred.info)
