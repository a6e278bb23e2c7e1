"""SALAD global descriptor: DINOv2 ViT-B/14 (transformers ``Dinov2Model``) + our SALAD head (salad_model.py).

| call | input | output |
|---|---|---|
| ``SaladDescriptor(cfg)`` | :class:`SaladConfig` (``weights`` = dino_salad.ckpt) | fails fast with :class:`WeightsMissingError` when absent |
| ``describe(images)`` | (N, H, W, 3) uint8 RGB | (N, 8448) float32, rows unit L2 norm |

Preprocessing (as the published evaluation): square bilinear resize to ``image_size_px`` (322 or 336, a
multiple of 14; the aspect ratio is not kept), ImageNet mean/std. The checkpoint is a plain state_dict with
``backbone.model.*`` (official DINOv2 names) and ``aggregator.*``; :func:`official_to_hf` maps the backbone
names onto transformers' (qkv split into q/k/v, ``attn.proj`` -> ``o_proj``, ``ls*.gamma`` ->
``layer_scale*.lambda1``, ``norm`` -> ``layernorm``) and loading is strict. Positional embeddings are
interpolated with DINOv2's own formula (bicubic, ``+0.1`` offset, no antialias), not transformers'.
"""
from __future__ import annotations

import logging
import re

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from rigor.backends import device as dev
from rigor.backends.salad_model import SaladAggregator
from rigor.backends.weights import SALAD, hash_and_verify, require_file, strict_load
from rigor.config.backends import SaladConfig
from rigor.errors import BackendError, WeightsMissingError

log = logging.getLogger(__name__)

PATCH = 14
_MEAN = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
_STD = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)
_RENAMES = [  # official DINOv2 (suffix after "blocks.i.") -> transformers 5.x (after "encoder.layer.i.")
    ("norm1.", "norm1."), ("norm2.", "norm2."), ("mlp.fc1.", "mlp.fc1."), ("mlp.fc2.", "mlp.fc2."),
    ("attn.proj.", "attention.o_proj."), ("ls1.gamma", "layer_scale1.lambda1"),
    ("ls2.gamma", "layer_scale2.lambda1")]
_TOP = {"cls_token": "embeddings.cls_token", "pos_embed": "embeddings.position_embeddings",
        "mask_token": "embeddings.mask_token", "patch_embed.proj.weight": "embeddings.patch_embeddings.projection.weight",
        "patch_embed.proj.bias": "embeddings.patch_embeddings.projection.bias",
        "norm.weight": "layernorm.weight", "norm.bias": "layernorm.bias"}


def backbone_config(hidden: int = 768, layers: int = 12, heads: int = 12):
    """``Dinov2Config`` of DINOv2 ViT-B/14 (LVD-142M release: 518 px, LayerScale 1.0, LN eps 1e-6)."""
    from transformers import Dinov2Config

    return Dinov2Config(hidden_size=hidden, num_hidden_layers=layers, num_attention_heads=heads, patch_size=PATCH,
                        image_size=518, layerscale_value=1.0, layer_norm_eps=1e-6)


def official_to_hf(sd: dict) -> dict:
    """Official DINOv2 backbone keys (no prefix) -> transformers ``Dinov2Model`` keys; unknown keys kept as-is
    so that strict loading reports them."""
    out = {}
    for k, v in sd.items():
        m = re.fullmatch(r"blocks\.(\d+)\.(.+)", k)
        if k in _TOP:
            out[_TOP[k]] = v
        elif m and m.group(2) in ("attn.qkv.weight", "attn.qkv.bias"):
            kind = m.group(2).rsplit(".", 1)[1]
            for name, part in zip(("q_proj", "k_proj", "v_proj"), v.chunk(3, dim=0)):
                out[f"encoder.layer.{m.group(1)}.attention.{name}.{kind}"] = part.clone()
        elif m:
            new = next((b + m.group(2)[len(a):] for a, b in _RENAMES if m.group(2).startswith(a)), None)
            out[f"encoder.layer.{m.group(1)}.{new}" if new else k] = v
        else:
            out[k] = v
    return out


def hf_to_official(sd: dict) -> dict:
    """Inverse of :func:`official_to_hf` (q/k/v re-fused into ``attn.qkv``)."""
    top = {v: k for k, v in _TOP.items()}
    out, qkv = {}, {}
    for k, v in sd.items():
        m = re.fullmatch(r"encoder\.layer\.(\d+)\.(.+)", k)
        if k in top:
            out[top[k]] = v
        elif m and (q := re.fullmatch(r"attention\.([qkv])_proj\.(weight|bias)", m.group(2))):
            qkv.setdefault((m.group(1), q.group(2)), {})[q.group(1)] = v
        elif m:
            old = next((a + m.group(2)[len(b):] for a, b in _RENAMES if m.group(2).startswith(b)), m.group(2))
            out[f"blocks.{m.group(1)}.{old}"] = v
        else:
            out[k] = v
    for (i, kind), parts in qkv.items():
        out[f"blocks.{i}.attn.qkv.{kind}"] = torch.cat([parts["q"], parts["k"], parts["v"]], dim=0)
    return out


def dinov2_pos_embed(pos_embed: torch.Tensor, h_px: int, w_px: int, offset: float = 0.1) -> torch.Tensor:
    """(1, 1 + M*M, C) learned grid -> (1, 1 + h*w, C) for an (h_px, w_px) input, rows first (DINOv2's formula:
    bicubic with ``scale_factor = (n + 0.1) / M``, no antialias, computed in fp32)."""
    h0, w0 = h_px // PATCH, w_px // PATCH
    cls, grid = pos_embed[:, :1], pos_embed[:, 1:].float()
    M, C = int(round(grid.shape[1] ** 0.5)), grid.shape[-1]
    if (h0, w0) == (M, M):
        return pos_embed
    g = F.interpolate(grid.reshape(1, M, M, C).permute(0, 3, 1, 2), mode="bicubic", antialias=False,
                      scale_factor=((h0 + offset) / M, (w0 + offset) / M))
    return torch.cat([cls, g.permute(0, 2, 3, 1).reshape(1, -1, C).to(pos_embed.dtype)], dim=1)


class SaladNet(nn.Module):
    """Backbone + aggregator. ``forward(pixels (B, 3, S, S) normalised) -> (B, D)``."""

    def __init__(self, config=None, **aggregator_kwargs):
        super().__init__()
        from transformers import Dinov2Model

        config = config or backbone_config()
        self.backbone = Dinov2Model(config)
        self.aggregator = SaladAggregator(num_channels=config.hidden_size, **aggregator_kwargs)
        self.eval()

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        B, _, H, W = pixels.shape
        emb = self.backbone.embeddings
        tokens = emb.patch_embeddings(pixels)
        tokens = torch.cat([emb.cls_token.expand(B, -1, -1), tokens], dim=1)
        tokens = tokens + dinov2_pos_embed(emb.position_embeddings, H, W).to(tokens.dtype)
        tokens = self.backbone.layernorm(self.backbone.encoder(tokens).last_hidden_state)
        patches = tokens[:, 1:].transpose(1, 2).reshape(B, -1, H // PATCH, W // PATCH)
        return self.aggregator(patches, tokens[:, 0])

    def state_dict_official(self) -> dict:
        """State dict under the published checkpoint's names (``backbone.model.*``, ``aggregator.*``)."""
        sd = {k: v.detach().clone() for k, v in self.backbone.state_dict().items()}
        out = {f"backbone.model.{k}": v for k, v in hf_to_official(sd).items()}
        out.update({f"aggregator.{k}": v for k, v in self.aggregator.state_dict().items()})
        return out

    def load_official(self, sd: dict, what: str = "SALAD checkpoint") -> None:
        """Strictly load a published-layout state dict (see module docstring for the mapping)."""
        back = {k.removeprefix("backbone.model."): v for k, v in sd.items() if k.startswith("backbone.model.")}
        agg = {k.removeprefix("aggregator."): v for k, v in sd.items() if k.startswith("aggregator.")}
        other = sorted(k for k in sd if not k.startswith(("backbone.model.", "aggregator.")))
        if other:
            raise WeightsMissingError(f"{what} has {len(other)} key(s) outside backbone.model./aggregator.: "
                                      f"{', '.join(other[:6])}")
        back = _match_shapes(official_to_hf(back), self.backbone.state_dict())
        strict_load(self.backbone, back, f"{what} (backbone.model.*)")
        strict_load(self.aggregator, _match_shapes(agg, self.aggregator.state_dict()), f"{what} (aggregator.*)")


def _match_shapes(sd: dict, own: dict) -> dict:
    """Reshape same-size tensors whose layout differs only by singleton dims (mask_token, dust_bin)."""
    return {k: (v.reshape(own[k].shape) if k in own and v.shape != own[k].shape and v.numel() == own[k].numel()
                else v) for k, v in sd.items()}


def read_checkpoint(path) -> dict:
    """``torch.load`` a plain state_dict (tensors only; a Lightning ``{"state_dict": ...}`` is unwrapped)."""
    try:
        sd = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:
        raise WeightsMissingError(f"cannot read SALAD checkpoint {path}: {type(exc).__name__}: {exc}") from exc
    if isinstance(sd, dict) and "state_dict" in sd and isinstance(sd["state_dict"], dict):
        sd = sd["state_dict"]
    if not isinstance(sd, dict):
        raise WeightsMissingError(f"SALAD checkpoint {path} is not a state_dict ({type(sd).__name__})")
    return sd


def preprocess(images: np.ndarray, size_px: int) -> torch.Tensor:
    """(N, H, W, 3) uint8 -> (N, 3, S, S) float32: square bilinear resize (antialiased, like PIL), ImageNet norm."""
    x = torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float() / 255.0
    if x.shape[-2:] != (size_px, size_px):
        x = F.interpolate(x, size=(size_px, size_px), mode="bilinear", align_corners=False, antialias=True)
    return (x - _MEAN) / _STD


class SaladDescriptor:
    """:class:`rigor.backends.protocols.Descriptor`: DINOv2-B/14 + SALAD, 8448-d unit vectors."""

    def __init__(self, cfg: SaladConfig, net: SaladNet | None = None):
        """Loads ``cfg.weights`` strictly into ``net`` (default: the published ViT-B/14 + SALAD; tests pass a
        tiny :class:`SaladNet`). Fails fast when the file is absent."""
        if cfg.image_size_px % PATCH:
            raise BackendError(f"descriptor.salad.image_size_px={cfg.image_size_px} must be a multiple of 14 "
                               "(322 or 336)")
        self.cfg = cfg
        path = require_file(SALAD, cfg.weights)  # fails fast, before building anything
        self._sha = hash_and_verify(SALAD, {"dino_salad.ckpt": path})
        net = net if net is not None else SaladNet()
        net.load_official(read_checkpoint(path), f"SALAD checkpoint {path}")
        self.device = dev.select_device(cfg.device)
        self.dtype = dev.select_autocast_dtype(self.device, "auto")
        self.net = net.eval().to(self.device)

    @property
    def dim(self) -> int:
        return self.net.aggregator.out_dim

    @property
    def identity(self) -> dict:
        return {"kind": "salad", "sha256": {n: s["sha256"] for n, s in self._sha.items()},
                "image_size_px": self.cfg.image_size_px, "dim": self.dim, "dtype": dev.dtype_name(self.dtype)}

    def describe(self, images: np.ndarray) -> np.ndarray:
        """(N, H, W, 3) uint8 RGB -> (N, D) float32 unit rows, in batches of ``cfg.batch_size``."""
        images = np.asarray(images)
        if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
            raise BackendError(f"SALAD needs (N, H, W, 3) uint8 images, got {images.shape} {images.dtype}")
        out = []
        for i in range(0, len(images), self.cfg.batch_size):
            x = preprocess(images[i:i + self.cfg.batch_size], self.cfg.image_size_px).to(self.device)
            with torch.inference_mode(), dev.autocast_context(self.device, self.dtype):
                d = self.net(x)
            out.append(F.normalize(d.float(), dim=-1).cpu().numpy())  # re-normalise in fp32 after autocast
        desc = np.concatenate(out) if out else np.zeros((0, self.dim), np.float32)
        if not np.all(np.isfinite(desc)):
            raise BackendError("SALAD produced non-finite descriptors; check the checkpoint")
        return desc.astype(np.float32)
