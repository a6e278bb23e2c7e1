"""Weight-free maskers: which view pixels to suppress (True = suppress; docs/architecture.md §4).

| masker | ``mask(views)`` returns (N, H, W) bool from N ``ViewInput`` of (H, W) |
|---|---|
| ``NoneMasker`` | all False |
| ``OracleMasker`` | the synthetic ground-truth person masks (``ViewInput.gt_mask``) |
| ``HogPersonMasker`` | OpenCV's HOG people detector (a linear SVM shipped inside OpenCV, no files), boxes filled and dilated |
| ``StaticMaskMasker(inner, path, project)`` | ``inner``'s mask OR a static device mask projected from an equirect PNG |
"""
from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Callable, Sequence

import cv2
import numpy as np

from rigor.backends.protocols import Masker, ViewInput
from rigor.errors import BackendError


def _empty(views: Sequence[ViewInput]) -> np.ndarray:
    if len(views) == 0:
        return np.zeros((0, 0, 0), bool)
    h, w = views[0].image.shape[:2]
    return np.zeros((len(views), h, w), bool)


class NoneMasker:
    """Suppresses nothing."""

    identity = {"kind": "none"}

    def mask(self, views: Sequence[ViewInput]) -> np.ndarray:
        return _empty(views)


class OracleMasker:
    """Ground-truth person masks of a synthetic capture (the renderer's)."""

    identity = {"kind": "oracle"}

    def mask(self, views: Sequence[ViewInput]) -> np.ndarray:
        out = _empty(views)
        for i, v in enumerate(views):
            if v.gt_mask is None:
                raise BackendError(f"the oracle masker needs ground-truth masks, but panorama {v.pano_index} "
                                   f"view {v.view_index} has none (not a synthetic capture); use "
                                   "masker.kind: hog, none or grounded-sam")
            if v.gt_mask.shape != out.shape[1:]:
                raise BackendError(f"ground-truth mask {v.gt_mask.shape} does not match view {out.shape[1:]}")
            out[i] = v.gt_mask
        return out


def hog_available() -> bool:
    """True when this OpenCV build has the HOG people detector (OpenCV 4; OpenCV 5 moved it to contrib)."""
    return hasattr(cv2, "HOGDescriptor") and hasattr(cv2.HOGDescriptor, "getDefaultPeopleDetector")


class HogPersonMasker:
    """OpenCV HOG + linear SVM people detector (Dalal-Triggs). Boxes are filled, then dilated by
    ``dilate_px``. Detection runs on a copy upscaled so the view's height is at least ``min_height_px``
    (the detector window is 64 x 128 pixels)."""

    def __init__(self, hit_threshold: float = 0.0, dilate_px: int = 5, min_height_px: int = 256):
        if not hog_available():
            raise BackendError(
                f"OpenCV {cv2.__version__} has no HOG people detector (OpenCV 5 moved it to the contrib "
                "modules); install an OpenCV build with HOGDescriptor, or use masker.kind: oracle, none or "
                "grounded-sam")
        self._hog = cv2.HOGDescriptor()
        self._hog.setSVMDetector(cv2.HOGDescriptor.getDefaultPeopleDetector())
        self.hit_threshold, self.dilate_px, self.min_height_px = hit_threshold, dilate_px, min_height_px

    @property
    def identity(self) -> dict:
        return {"kind": "hog", "opencv": cv2.__version__, "hit_threshold": self.hit_threshold,
                "dilate_px": self.dilate_px, "min_height_px": self.min_height_px}

    def mask(self, views: Sequence[ViewInput]) -> np.ndarray:
        out = _empty(views)
        for i, v in enumerate(views):
            out[i] = self._one(v.image)
        return out

    def _one(self, image: np.ndarray) -> np.ndarray:
        h, w = image.shape[:2]
        f = max(1.0, self.min_height_px / h)
        img = cv2.resize(image, (round(w * f), round(h * f))) if f > 1 else image
        boxes, _ = self._hog.detectMultiScale(cv2.cvtColor(img, cv2.COLOR_RGB2GRAY),
                                              hitThreshold=self.hit_threshold, winStride=(8, 8))
        m = np.zeros((h, w), np.uint8)
        for x, y, bw, bh in np.asarray(boxes).reshape(-1, 4) / f:
            m[max(0, int(y)):int(np.ceil(y + bh)), max(0, int(x)):int(np.ceil(x + bw))] = 1
        if self.dilate_px > 0 and m.any():
            k = 2 * self.dilate_px + 1
            m = cv2.dilate(m, np.ones((k, k), np.uint8))
        return m.astype(bool)


class StaticMaskMasker:
    """OR of an inner masker and a fixed device mask (e.g. the camera operator's helmet or a pole).

    ``equirect_mask_path``: PNG of the equirect size ratio 2:1, nonzero = suppress; projected once to the
    four views with ``project`` ((H, W) bool -> (4, h, w) bool; the run passes the render stage's
    ``equirect_mask_to_views`` with its config, so the backends never import the method) and indexed by
    each view's ``view_index``.
    """

    def __init__(self, inner: Masker, equirect_mask_path: str | Path,
                 project: Callable[[np.ndarray], np.ndarray]):
        path = Path(equirect_mask_path)
        raw = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if raw is None:
            raise BackendError(f"{path}: cannot read the static mask (expected a grayscale/RGB PNG, "
                               "nonzero = suppress)")
        if raw.shape[1] != 2 * raw.shape[0]:
            raise BackendError(f"{path}: static mask is {raw.shape[1]}x{raw.shape[0]}, expected 2:1 equirect")
        self.inner = inner
        self.views_mask = np.asarray(project(raw != 0), dtype=bool)  # (4, h, w)
        self._sha = hashlib.sha256(path.read_bytes()).hexdigest()

    @property
    def identity(self) -> dict:
        return {"kind": "static", "mask_sha256": self._sha, "inner": self.inner.identity}

    def mask(self, views: Sequence[ViewInput]) -> np.ndarray:
        out = np.array(self.inner.mask(views), dtype=bool, copy=True)
        for i, v in enumerate(views):
            static = self.views_mask[int(v.view_index)]
            if static.shape != out.shape[1:]:
                raise BackendError(f"static mask views are {static.shape}, views are {out.shape[1:]}; "
                                   "render config and views disagree")
            out[i] |= static
        return out
