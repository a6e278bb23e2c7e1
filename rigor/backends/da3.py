"""Depth Anything 3 predictor (docs/architecture.md §4; the authors' code).

| call | input | output |
|---|---|---|
| ``DA3Predictor(cfg)`` | :class:`DA3Config` (local dir with config.json + model.safetensors, or a hub id) | fails fast with :class:`WeightsMissingError` before importing torch when weights are absent |
| ``predict(views, masks=None)`` | N ``ViewInput`` of one size (H, W); masks (N, H, W) bool, True = suppress | :class:`BlockPrediction` at the processed size (h, w) |

Conventions handled here (DA3 -> rigor):
- DA3's extrinsics are world-to-camera (N, 3, 4) OpenCV in the frame of the *reference view* DA3 picked
  (``ref_view_strategy``); we invert them and re-anchor, so the block frame is always **the first view's
  camera frame** (``T_block_cam[0] = I``), whatever view DA3 chose.
- Processed size: ``upper_bound_resize`` to ``process_res`` then each side to the nearest multiple of 14
  (768x512 -> 504x336). Depth, conf, K and ``images`` all live at (h, w). K is DA3's, untouched: DA3's own
  back-projection uses integer pixel indices as coordinates, exactly our pixel-centre convention.
- conf = max(DA3 conf - 1, 0) (DA3's activation is 1 + exp). Masks zero the confidence after inference,
  nearest-resized to (h, w); the RGB is never masked.
- Scale: arbitrary for the any-view models; metres for the nested model (``info["is_metric"]``).
"""
from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from rigor.backends import device as dev
from rigor.backends.weights import DA3_NESTED, KnownWeights, hash_and_verify, require_files, strict_load
from rigor.config.backends import DA3Config
from rigor.core.prediction import BlockPrediction, ViewInput
from rigor.errors import BackendError, PredictionError, WeightsMissingError
from rigor.geometry.poses import invert_pose, w2c_to_c2w

log = logging.getLogger(__name__)

CKPT_FILES = ["config.json", "model.safetensors"]
POSE_MODELS = ("da3-small", "da3-base", "da3-large", "da3-giant", "da3nested-giant-large")
RESIZE_METHOD = "upper_bound_resize"
_IMAGENET_MEAN = np.array([0.485, 0.456, 0.406])
_IMAGENET_STD = np.array([0.229, 0.224, 0.225])


def resolve_checkpoint_dir(cfg: DA3Config) -> Path:
    """Local checkpoint dir from ``cfg.weights``, else a hub snapshot of ``cfg.hub_id``; never guesses."""
    if cfg.weights is not None or cfg.hub_id is None:
        return require_files(DA3_NESTED, cfg.weights, CKPT_FILES)
    try:
        from huggingface_hub import snapshot_download
        path = snapshot_download(cfg.hub_id, allow_patterns=CKPT_FILES)
    except Exception as exc:  # offline, unknown id, auth: all mean "no weights"
        raise WeightsMissingError(f"could not fetch DA3 weights '{cfg.hub_id}' from the Hugging Face hub "
                                  f"({type(exc).__name__}: {exc}); download config.json + model.safetensors "
                                  "yourself and set predictor.da3.weights=DIR") from exc
    return require_files(DA3_NESTED, path, CKPT_FILES)


def read_model_name(ckpt_dir: Path) -> str:
    """The DA3 preset named by ``config.json`` (``{"model_name": ...}``); poseless presets are refused."""
    try:
        name = json.loads((ckpt_dir / "config.json").read_text())["model_name"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise WeightsMissingError(f"{ckpt_dir / 'config.json'} is not a DA3 config (need "
                                  f'{{"model_name": "da3-..."}}): {exc}') from exc
    if name not in POSE_MODELS:
        raise BackendError(f"DA3 preset '{name}' predicts no camera poses (or is unknown); use one of "
                           f"{', '.join(POSE_MODELS)} (recommended: DA3NESTED-GIANT-LARGE-1.1)")
    return name


def build_network(model_name: str):
    """A randomly initialised DA3 network for ``model_name`` (``DepthAnything3Net``/nested), eval mode.

    Built from DA3's packaged YAML without ``depth_anything_3.api`` so that rigor never imports evo (GPL),
    moviepy or pycolmap, which only that module pulls in.
    """
    os.environ.setdefault("DA3_LOG_LEVEL", "ERROR")  # DA3 prints its INFO/WARN lines to stdout
    from depth_anything_3.cfg import create_object, load_config
    from depth_anything_3.registry import MODEL_REGISTRY

    return create_object(load_config(MODEL_REGISTRY[model_name])).eval()


def read_state_dict(path: Path) -> dict:
    """model.safetensors -> network state_dict: aliases restored from the file's metadata (safetensors
    drops tensors that share memory, e.g. ``head.scratch.output_conv2_aux.*``) and the ``model.``
    prefix of the ``DepthAnything3`` wrapper stripped."""
    from safetensors import safe_open

    with safe_open(str(path), framework="pt") as fh:
        sd = {k: fh.get_tensor(k) for k in fh.keys()}
        meta = fh.metadata() or {}
    for alias, source in meta.items():
        if alias not in sd and source in sd:
            sd[alias] = sd[source]
    if any(k.startswith("model.") for k in sd):
        sd = {k.removeprefix("model."): v for k, v in sd.items()}
    return sd


def extrinsics_to_block(extrinsics: np.ndarray) -> np.ndarray:
    """DA3 world-to-camera (N, 3|4, 4) -> camera-to-block (N, 4, 4) float64, block = view 0's camera.

    Rotations are re-orthonormalised (SVD) so the poses are rigid to float64 precision.
    """
    c2w = w2c_to_c2w(np.asarray(extrinsics, dtype=np.float64))
    T = invert_pose(_rigid(c2w[:1]))[0] @ c2w
    return _rigid(T)


def _rigid(T: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(T[:, :3, :3])
    R = U @ Vt
    R[np.linalg.det(R) < 0] *= -1.0  # never happens for DA3's quaternion rotations; keeps det=+1 anyway
    out = np.array(T, dtype=np.float64, copy=True)
    out[:, :3, :3] = R
    out[:, 3] = (0.0, 0.0, 0.0, 1.0)
    return out


def resize_masks(masks: np.ndarray, h: int, w: int) -> np.ndarray:
    """(N, H, W) bool -> (N, h, w) bool by nearest-neighbour resampling (the processed size)."""
    import cv2

    if masks.shape[1:] == (h, w):
        return masks.astype(bool)
    return np.stack([cv2.resize(m.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
                     for m in masks])


def denormalise(x) -> np.ndarray:
    """DA3's ImageNet-normalised (N, 3, h, w) tensor -> (N, h, w, 3) uint8 RGB (the point colours)."""
    arr = x.permute(0, 2, 3, 1).cpu().numpy() * _IMAGENET_STD + _IMAGENET_MEAN
    return (np.clip(arr, 0.0, 1.0) * 255).astype(np.uint8)


def _check_views(views: Sequence[ViewInput], masks: np.ndarray | None) -> tuple[int, int]:
    if len(views) == 0:
        raise BackendError("DA3 predict() got no views")
    shapes = {v.image.shape for v in views}
    if len(shapes) != 1:
        raise BackendError(f"DA3 needs views of one size per call, got {sorted(shapes)}")
    H, W, C = views[0].image.shape
    if C != 3 or views[0].image.dtype != np.uint8:
        raise BackendError(f"DA3 views must be (H, W, 3) uint8 RGB, got {views[0].image.shape} "
                           f"{views[0].image.dtype}")
    if masks is not None and np.shape(masks) != (len(views), H, W):
        raise BackendError(f"masks must be (N, H, W) = {(len(views), H, W)}, got {np.shape(masks)}")
    return H, W


class DA3Predictor:
    """:class:`rigor.backends.protocols.Predictor` backed by Depth Anything 3 (any-view or nested)."""

    def __init__(self, cfg: DA3Config):
        self.cfg = cfg
        ckpt = resolve_checkpoint_dir(cfg)  # fails fast, before torch/DA3 are imported
        self.model_name = read_model_name(ckpt)
        known = DA3_NESTED if self.model_name == "da3nested-giant-large" else KnownWeights(self.model_name)
        self._sha = hash_and_verify(known, {n: ckpt / n for n in CKPT_FILES})
        import torch

        self.device = dev.select_device(cfg.device)
        self.dtype = dev.select_autocast_dtype(self.device, cfg.dtype)
        t0 = time.perf_counter()
        net = build_network(self.model_name)
        strict_load(net, read_state_dict(ckpt / "model.safetensors"), f"DA3 checkpoint {ckpt}")
        self.net = net.to(self.device)
        self._torch = torch
        from depth_anything_3.utils.io.input_processor import InputProcessor
        self._pre = InputProcessor()
        log.info("DA3 %s loaded from %s on %s (%s) in %.1f s", self.model_name, ckpt,
                 dev.describe_device(self.device), dev.dtype_name(self.dtype), time.perf_counter() - t0)

    @classmethod
    def from_network(cls, cfg: DA3Config, net, model_name: str) -> "DA3Predictor":
        """Wrap an already built (e.g. random-weight, for benches) DA3 network; identity has no sha256."""
        import torch
        from depth_anything_3.utils.io.input_processor import InputProcessor

        self = cls.__new__(cls)
        self.cfg, self.model_name, self._sha, self._torch = cfg, model_name, {}, torch
        self.device = dev.select_device(cfg.device)
        self.dtype = dev.select_autocast_dtype(self.device, cfg.dtype)
        self.net = net.eval().to(self.device)
        self._pre = InputProcessor()
        return self

    @property
    def identity(self) -> dict:
        """Kind, preset, weight sha256s and every setting that changes the output."""
        return {"kind": "da3", "model_name": self.model_name,
                "sha256": {n: s["sha256"] for n, s in self._sha.items()},
                "process_res": self.cfg.process_res, "process_res_method": RESIZE_METHOD,
                "ref_view_strategy": self.cfg.ref_view_strategy, "dtype": dev.dtype_name(self.dtype),
                "block_frame": "first_view"}

    @property
    def weights_status(self) -> dict:
        """``{file: {"sha256", "status": verified|mismatch|unknown}}`` for the loaded checkpoint."""
        return dict(self._sha)

    def predict(self, views: Sequence[ViewInput], masks: np.ndarray | None = None) -> BlockPrediction:
        """One forward over all N views (a 32-view block or a 40-view joint window).

        ``masks`` (N, H, W) bool at the view size, True = suppress: zeroes conf there after inference.
        """
        H, W = _check_views(views, masks)
        torch = self._torch
        x, _, _ = self._pre([v.image for v in views], None, None, self.cfg.process_res, RESIZE_METHOD,
                            num_workers=1, sequential=True, desc=None)
        t0 = time.perf_counter()
        try:
            with torch.inference_mode(), dev.autocast_context(self.device, self.dtype):
                raw = self.net(x[None].to(self.device).float(), None, None, [], False, False,
                               self.cfg.ref_view_strategy)
        except AssertionError as exc:  # the nested model asserts >10 non-sky pixels
            raise PredictionError(f"DA3 forward failed on {len(views)} views: {exc}") from exc
        if self.device.type == "cuda":
            torch.cuda.synchronize(self.device)
        forward_s = time.perf_counter() - t0
        return self._to_prediction(raw, x, masks, (H, W), forward_s)

    def _to_prediction(self, raw, x, masks, hw_in, forward_s: float) -> BlockPrediction:
        N, _, h, w = x.shape
        depth = raw["depth"].float().reshape(N, h, w).cpu().numpy()
        conf_raw = raw.get("depth_conf")
        if conf_raw is None or raw.get("extrinsics") is None:
            raise PredictionError(f"DA3 preset {self.model_name} returned no confidence/poses")
        conf = np.clip(conf_raw.float().reshape(N, h, w).cpu().numpy() - 1.0, 0.0, None)
        if masks is not None:
            conf[resize_masks(np.asarray(masks, dtype=bool), h, w)] = 0.0
        is_metric = bool(raw.get("is_metric", 0))
        scale = raw.get("scale_factor")
        pred = BlockPrediction(
            depth=depth.astype(np.float32), conf=conf.astype(np.float32),
            K=raw["intrinsics"].float().reshape(N, 3, 3).cpu().numpy().astype(np.float64),
            T_block_cam=extrinsics_to_block(raw["extrinsics"].float().reshape(N, -1, 4).cpu().numpy()),
            images=denormalise(x),
            info={"model_name": self.model_name, "processed_hw": [h, w], "input_hw": list(hw_in),
                  "is_metric": is_metric, "scale_factor": None if scale is None else float(scale),
                  "scale": "metres" if is_metric else "arbitrary (up to scale)",
                  "dtype": dev.dtype_name(self.dtype), "forward_s": round(forward_s, 4),
                  "ref_view_strategy": self.cfg.ref_view_strategy, "block_frame": "first_view"})
        pred.validate(N)
        bad = ~np.isfinite(pred.depth) | (pred.depth <= 0)
        if bad.any():  # partial garbage: keep the block, but never trust those pixels
            pred.depth[bad] = 0.0
            pred.conf[bad] = 0.0
            pred.info["n_invalid_depth"] = int(bad.sum())
        return pred
