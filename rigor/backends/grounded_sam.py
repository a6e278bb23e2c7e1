"""Person masks from Grounding DINO (text-prompted boxes) + SAM 2 (box-prompted masks), via transformers.

| call | input | output |
|---|---|---|
| ``GroundedSamMasker(cfg)`` | :class:`GroundedSamConfig`: local Grounding DINO dir (weights + tokenizer) and SAM 2 dir | fails fast with :class:`WeightsMissingError` when a dir is absent |
| ``mask(views)`` | N ``ViewInput`` (H, W, 3) uint8 | (N, H, W) bool, True = suppress |

Per view (the reference pipeline's recipe): detect boxes for ``prompt`` ("person.helmet.") keeping queries whose
best token probability exceeds ``box_threshold`` and that have a prompt token above ``text_threshold``;
segment each box with SAM 2 (single-mask output); refine each instance (close with a (2r+1)^2 ellipse,
r = 3, fill holes, dilate with r = 5); union. Pre- and post-processing are done here by hand (so
no image-processor config or torchvision feature is needed): Grounding DINO gets the shorter side resized to
``detector_short_side_px`` (longer side capped), SAM 2 a square resize to its configured input size; both
ImageNet-normalised. Runs in fp32 (no autocast).
"""
from __future__ import annotations

import logging
from typing import Sequence

import numpy as np

from rigor.backends import device as dev
from rigor.backends.weights import GROUNDING_DINO, SAM2, require_files
from rigor.config.backends import GroundedSamConfig
from rigor.core.prediction import ViewInput
from rigor.errors import BackendError

log = logging.getLogger(__name__)

_MEAN = np.array([0.485, 0.456, 0.406], np.float32)
_STD = np.array([0.229, 0.224, 0.225], np.float32)
SPECIAL_IDS = (101, 102, 1012, 1029)  # BERT [CLS], [SEP], ".", "?": never a phrase token


def refine_instance(mask: np.ndarray, close_radius_px: int, dilate_radius_px: int) -> np.ndarray:
    """(H, W) bool -> bool: morphological close (ellipse 2r+1), hole filling, dilation (ellipse 2r+1)."""
    import cv2
    from scipy.ndimage import binary_fill_holes

    m = mask.astype(np.uint8)
    if close_radius_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * close_radius_px + 1,) * 2)
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, k)
    m = binary_fill_holes(m > 0).astype(np.uint8)
    if dilate_radius_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * dilate_radius_px + 1,) * 2)
        m = cv2.dilate(m, k)
    return m > 0


def _normalised(image: np.ndarray, h: int, w: int):
    """(H, W, 3) uint8 -> (1, 3, h, w) float32 tensor, bilinear resize, ImageNet normalisation."""
    import cv2
    import torch

    x = image if image.shape[:2] == (h, w) else cv2.resize(image, (w, h), interpolation=cv2.INTER_LINEAR)
    x = (x.astype(np.float32) / 255.0 - _MEAN) / _STD
    return torch.from_numpy(x).permute(2, 0, 1)[None].contiguous()


def detector_size(H: int, W: int, short_px: int, max_px: int) -> tuple[int, int]:
    """Grounding DINO's resize: shorter side -> ``short_px`` unless the longer would exceed ``max_px``."""
    s = min(short_px / min(H, W), max_px / max(H, W))
    return max(1, int(round(H * s))), max(1, int(round(W * s)))


def select_boxes(logits, boxes, input_ids, H: int, W: int, box_thr: float, text_thr: float) -> np.ndarray:
    """Detector outputs for one image -> (K, 4) float32 xyxy pixel boxes in the (H, W) image.

    ``logits`` (Q, T) token logits, ``boxes`` (Q, 4) normalised cx, cy, w, h, ``input_ids`` (L,).
    """
    import torch

    probs = logits.sigmoid()
    L = int(input_ids.shape[0])
    phrase = ~torch.isin(input_ids, torch.tensor(SPECIAL_IDS, device=input_ids.device))
    keep = probs.max(dim=-1).values > box_thr
    keep &= (probs[:, :L][:, phrase] > text_thr).any(dim=-1) if bool(phrase.any()) else keep
    b = boxes[keep].float()
    xyxy = torch.stack([b[:, 0] - b[:, 2] / 2, b[:, 1] - b[:, 3] / 2, b[:, 0] + b[:, 2] / 2,
                        b[:, 1] + b[:, 3] / 2], dim=-1) * torch.tensor([W, H, W, H], dtype=torch.float32)
    xyxy[:, 0::2] = xyxy[:, 0::2].clamp(0, W - 1)
    xyxy[:, 1::2] = xyxy[:, 1::2].clamp(0, H - 1)
    return xyxy.cpu().numpy()


def load_pretrained_strict(cls, directory, what: str):
    """``cls.from_pretrained(directory)`` that refuses missing/unexpected/mis-shaped keys (transformers
    would otherwise initialise missing weights at random with only a warning)."""
    from rigor.errors import WeightsMissingError

    model, info = cls.from_pretrained(str(directory), output_loading_info=True)
    bad = {k: list(v) for k, v in info.items() if k in ("missing_keys", "unexpected_keys", "mismatched_keys") and v}
    if bad:
        raise WeightsMissingError(f"{what} at {directory} does not match {cls.__name__}: "
                                  + "; ".join(f"{k}: {', '.join(map(str, v[:6]))}" for k, v in bad.items()))
    return model.eval()


class GroundedSamMasker:
    """:class:`rigor.backends.protocols.Masker`: Grounding DINO boxes -> SAM 2 masks -> refined union."""

    def __init__(self, cfg: GroundedSamConfig):
        det_dir = require_files(GROUNDING_DINO, cfg.detector_weights)
        seg_dir = require_files(SAM2, cfg.segmenter_weights)
        from transformers import AutoTokenizer, GroundingDinoForObjectDetection, Sam2Model

        from rigor.backends.weights import hash_and_verify
        from rigor.errors import WeightsMissingError

        try:
            tok = AutoTokenizer.from_pretrained(str(det_dir))
        except Exception as exc:
            raise WeightsMissingError(f"Grounding DINO dir {det_dir} has no usable tokenizer files "
                                      f"(vocab.txt/tokenizer.json from {GROUNDING_DINO.source}): {exc}") from exc
        ids = tok(prompt_text(cfg.prompt), return_tensors="pt")["input_ids"]
        sha = {"detector": hash_and_verify(GROUNDING_DINO, {"model.safetensors": det_dir / "model.safetensors"}),
               "segmenter": hash_and_verify(SAM2, {"model.safetensors": seg_dir / "model.safetensors"})}
        self._init(cfg, load_pretrained_strict(GroundingDinoForObjectDetection, det_dir, "Grounding DINO"),
                   load_pretrained_strict(Sam2Model, seg_dir, "SAM 2"), ids,
                   {k: v["model.safetensors"]["sha256"] for k, v in sha.items()})

    @classmethod
    def from_models(cls, cfg: GroundedSamConfig, detector, segmenter, input_ids) -> "GroundedSamMasker":
        """Wrap already built models (tests: random tiny configs) and pre-tokenised prompt ids (1, L)."""
        self = cls.__new__(cls)
        self._init(cfg, detector.eval(), segmenter.eval(), input_ids, {})
        return self

    def _init(self, cfg, detector, segmenter, input_ids, sha: dict) -> None:
        import torch

        self.cfg, self._sha = cfg, sha
        self.device = dev.select_device(cfg.device)
        self.detector, self.segmenter = detector.to(self.device), segmenter.to(self.device)
        self.input_ids = torch.as_tensor(input_ids).reshape(1, -1).to(self.device)
        self.sam_size = int(segmenter.config.prompt_encoder_config.image_size)

    @property
    def identity(self) -> dict:
        c = self.cfg
        return {"kind": "grounded-sam", "sha256": dict(self._sha), "prompt": prompt_text(c.prompt),
                "box_threshold": c.box_threshold, "text_threshold": c.text_threshold,
                "close_radius_px": c.close_radius_px, "dilate_radius_px": c.dilate_radius_px,
                "detector_short_side_px": c.detector_short_side_px, "detector_max_side_px": c.detector_max_side_px}

    def mask(self, views: Sequence[ViewInput]) -> np.ndarray:
        """N views -> (N, H, W) bool union of refined person/helmet instances (True = suppress)."""
        if len(views) == 0:
            raise BackendError("masker got no views")
        return np.stack([self.mask_image(v.image) for v in views])

    def mask_image(self, image: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 -> (H, W) bool."""
        import torch

        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise BackendError(f"masker needs (H, W, 3) uint8 RGB, got {image.shape} {image.dtype}")
        H, W = image.shape[:2]
        boxes = self.detect(image)
        out = np.zeros((H, W), bool)
        if len(boxes) == 0:
            return out
        S = self.sam_size
        scaled = torch.from_numpy(boxes * np.array([S / W, S / H, S / W, S / H], np.float32))[None]
        with torch.inference_mode():
            res = self.segmenter(pixel_values=_normalised(image, S, S).to(self.device),
                                 input_boxes=scaled.to(self.device), multimask_output=False)
        logits = res.pred_masks[0, :, 0].float()[:, None]  # (K, 1, s, s)
        full = torch.nn.functional.interpolate(logits, size=(H, W), mode="bilinear", align_corners=False)
        for inst in (full[:, 0] > 0.0).cpu().numpy():
            out |= refine_instance(inst, self.cfg.close_radius_px, self.cfg.dilate_radius_px)
        return out

    def detect(self, image: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 -> (K, 4) xyxy boxes in image pixels for the prompt."""
        import torch

        H, W = image.shape[:2]
        h, w = detector_size(H, W, self.cfg.detector_short_side_px, self.cfg.detector_max_side_px)
        ids = self.input_ids
        with torch.inference_mode():
            res = self.detector(pixel_values=_normalised(image, h, w).to(self.device), input_ids=ids,
                                attention_mask=torch.ones_like(ids), token_type_ids=torch.zeros_like(ids),
                                pixel_mask=torch.ones((1, h, w), dtype=torch.long, device=self.device))
        return select_boxes(res.logits[0], res.pred_boxes[0], ids[0], H, W,
                            self.cfg.box_threshold, self.cfg.text_threshold)


def prompt_text(prompt: str) -> str:
    """Grounding DINO's prompt form: lower case, every phrase ending with "." ("person.helmet.")."""
    p = prompt.strip().lower()
    return p if p.endswith(".") else p + "."
