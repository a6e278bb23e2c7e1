"""The stage units of one reconstruction (architecture.md §2). Each unit: a content key from its stage name
and version, its own config section, the backend identity and its inputs' keys; then compute-or-reuse.

Panoramas are rendered in chunks of ``PANOS_PER_CHUNK`` = 4 panoramas (16 views = the block step), so block
k reads render chunks k and k+1 and a descriptor chunk is a render chunk.
"""
from __future__ import annotations

import hashlib
import logging

import numpy as np

from rigor.core.prediction import ViewInput
from rigor.method.blocks import Block, make_blocks
from rigor.io.capture import load_gt_mask
from rigor.io.images import read_equirect
from rigor.io.store import ArtifactRef, make_key
from rigor.pipeline.arrays import prediction_from_arrays, prediction_to_arrays
from rigor.pipeline.context import RunContext
from rigor.method.render import equirect_mask_to_views, equirect_to_views

log = logging.getLogger(__name__)

PANOS_PER_CHUNK = 4
VERSIONS = {"render": "1", "predict": "1", "align": "2", "repair": "1", "describe": "1", "retrieve": "1",
            "joint": "1", "verify": "2", "graph": "2", "fuse": "1"}


def cfg_json(section) -> dict:
    return section.model_dump(mode="json")


def n_chunks(ctx: RunContext) -> int:
    return -(-ctx.capture.n_panoramas // PANOS_PER_CHUNK)


def blocks_of(ctx: RunContext) -> list[Block]:
    return make_blocks(4 * ctx.capture.n_panoramas, ctx.cfg.blocks.size_views, ctx.cfg.blocks.overlap_views)


def pano_key(ctx: RunContext, index: int) -> str:
    pano = ctx.capture.panoramas[index]
    h = hashlib.sha256(ctx.capture.path_of(pano).read_bytes())
    h.update(repr(pano.timestamp_s).encode())
    return h.hexdigest()


# ---------------------------------------------------------------- render (+ masks)
def render_chunk(ctx: RunContext, c: int) -> ArtifactRef:
    panos = range(c * PANOS_PER_CHUNK, min((c + 1) * PANOS_PER_CHUNK, ctx.capture.n_panoramas))
    key = make_key("render", VERSIONS["render"], {"render": cfg_json(ctx.cfg.render),
                   "masker": cfg_json(ctx.cfg.masker)}, ctx.masker.identity, [pano_key(ctx, i) for i in panos])

    def compute():
        views, masks = [], []
        for i in panos:
            pano = ctx.capture.panoramas[i]
            v = equirect_to_views(read_equirect(ctx.capture.path_of(pano)), ctx.cfg.render)
            gt = None
            if ctx.capture.ground_truth is not None:
                gt = equirect_mask_to_views(load_gt_mask(ctx.capture, pano.index), ctx.cfg.render)
            inputs = [ViewInput(v[j], i, j, pano.timestamp_s, None if gt is None else gt[j]) for j in range(4)]
            views.append(v)
            masks.append(ctx.masker.mask(inputs))
        arrays = {"views": np.stack(views), "masks": np.stack(masks).astype(bool)}
        return arrays, {"panoramas": list(panos)}, {"panoramas": len(panos)}

    return ctx.unit(f"render/chunk-{c:04d}", "render", "views", key, compute)


def load_views(ctx: RunContext, render_refs: list[ArtifactRef], view_ids: list[int]):
    """Images (n, H, W, 3) and masks (n, H, W) of global views ``view_ids``."""
    cache: dict[int, dict] = {}
    images, masks = [], []
    for g in view_ids:
        p, v = divmod(g, 4)
        c = p // PANOS_PER_CHUNK
        if c not in cache:
            cache[c], _ = ctx.store.read(render_refs[c])
        images.append(cache[c]["views"][p - c * PANOS_PER_CHUNK, v])
        masks.append(cache[c]["masks"][p - c * PANOS_PER_CHUNK, v])
    return np.stack(images), np.stack(masks)


def view_inputs(ctx: RunContext, images: np.ndarray, view_ids: list[int]) -> list[ViewInput]:
    out = []
    for img, g in zip(images, view_ids):
        p, v = divmod(g, 4)
        out.append(ViewInput(img, p, v, ctx.capture.panoramas[p].timestamp_s))
    return out


def chunks_of_views(view_ids) -> list[int]:
    return sorted({(g // 4) // PANOS_PER_CHUNK for g in view_ids})


def predict_views(ctx: RunContext, render_refs, view_ids: list[int]):
    images, masks = load_views(ctx, render_refs, view_ids)
    with ctx.predict_lock:
        pred = ctx.predictor.predict(view_inputs(ctx, images, view_ids))
    pred.validate(len(view_ids))
    return pred.with_masks(masks)


# ---------------------------------------------------------------- predict
def predictor_key_part(ctx: RunContext) -> dict:
    return {"predictor": cfg_json(ctx.cfg.predictor)}


def predict_block(ctx: RunContext, block: Block, render_refs: list[ArtifactRef]) -> ArtifactRef:
    ids = list(block.view_ids)
    key = make_key("predict", VERSIONS["predict"], predictor_key_part(ctx), ctx.predictor.identity,
                   [render_refs[c].key for c in chunks_of_views(ids)] + [str(ids)])

    def compute():
        pred = predict_views(ctx, render_refs, ids)
        arrays, attrs = prediction_to_arrays(pred)
        return arrays, attrs, {"views": len(ids), "shape": list(pred.depth.shape)}

    return ctx.unit(f"predict/block-{block.index:04d}", "predict", "prediction", key, compute)


def load_prediction(ctx: RunContext, ref: ArtifactRef):
    arrays, attrs = ctx.store.read(ref)
    return prediction_from_arrays(arrays, attrs)
