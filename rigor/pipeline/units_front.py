"""The stage units of one reconstruction (docs/architecture.md §2): render and predict, and the view helpers the
loop units share. Each unit: a content key from its stage's declaration (rigor/pipeline/stage_keys.py:
version, the config sections it reads, the backend identity, its inputs' keys); then compute-or-reuse.

Panoramas are rendered in chunks of ``PANOS_PER_CHUNK`` = 4 panoramas (16 views = the block step), so block
k reads render chunks k and k+1 and a descriptor chunk is a render chunk. Global view id ``g = 4 pano + v``.
"""
from __future__ import annotations

import hashlib
import logging

import numpy as np

import rigor.method.render as render_stage
from rigor.core.prediction import BlockPrediction, ViewInput
from rigor.geometry.views import N_VIEWS
from rigor.io.capture import load_gt_mask
from rigor.io.images import read_equirect
from rigor.io.store import ArtifactRef
from rigor.method.blocks import Block, make_blocks
from rigor.method.render import equirect_mask_to_views, equirect_to_views
from rigor.pipeline.arrays import prediction_from_arrays, prediction_to_arrays
from rigor.pipeline.context import RunContext
from rigor.pipeline.stage_keys import StageDecl, stage_config, unit_key

log = logging.getLogger(__name__)

PANOS_PER_CHUNK = 4
# The render unit also runs the masker backend, so its key covers the masker section too.
RENDER = StageDecl.of(render_stage).plus("masker")
# Backend stages: their code is the backend (its identity enters the key), their declaration lives here.
PREDICT = StageDecl("1", ("predictor",), __name__ + ".PREDICT")


def n_chunks(ctx: RunContext) -> int:
    """Number of render chunks: ceil(panoramas / PANOS_PER_CHUNK)."""
    return -(-ctx.capture.n_panoramas // PANOS_PER_CHUNK)


def blocks_of(ctx: RunContext) -> list[Block]:
    """The run's blocks over its 4 P views (``cfg.blocks``: size and overlap in views)."""
    return make_blocks(N_VIEWS * ctx.capture.n_panoramas, ctx.cfg.blocks.size_views, ctx.cfg.blocks.overlap_views)


def pano_key(ctx: RunContext, index: int) -> str:
    """Content key of panorama ``index``: sha256 of its image file's bytes and its timestamp (seconds)."""
    pano = ctx.capture.panoramas[index]
    h = hashlib.sha256(ctx.capture.path_of(pano).read_bytes())
    h.update(repr(pano.timestamp_s).encode())
    return h.hexdigest()


# ---------------------------------------------------------------- render (+ masks)
def render_chunk(ctx: RunContext, c: int) -> ArtifactRef:
    """Render unit ``c``: the four views and masks of panoramas ``[4c, 4c + 4)`` (fewer in the last chunk).

    Args:
        c: chunk index, ``0 <= c < n_chunks(ctx)``.
    Returns:
        Ref of arrays ``views`` (n, 4, h, w, 3) uint8 and ``masks`` (n, 4, h, w) bool (True = dynamic, not
        used), n panoramas, (w, h) = ``render.width_px``, ``render.height_px``; view v looks along yaw 90°·v.
    """
    panos = range(c * PANOS_PER_CHUNK, min((c + 1) * PANOS_PER_CHUNK, ctx.capture.n_panoramas))
    key = unit_key("render", RENDER, ctx.cfg, ctx.masker.identity, [pano_key(ctx, i) for i in panos])
    cfg = stage_config(ctx.cfg, render_stage)

    def compute():
        views, masks = [], []
        for i in panos:
            pano = ctx.capture.panoramas[i]
            v = equirect_to_views(read_equirect(ctx.capture.path_of(pano)), cfg)
            gt = None
            if ctx.capture.ground_truth is not None:
                gt = equirect_mask_to_views(load_gt_mask(ctx.capture, pano.index), cfg)
            inputs = [ViewInput(v[j], i, j, pano.timestamp_s, None if gt is None else gt[j]) for j in range(N_VIEWS)]
            views.append(v)
            masks.append(ctx.masker.mask(inputs))
        arrays = {"views": np.stack(views), "masks": np.stack(masks).astype(bool)}
        return arrays, {"panoramas": list(panos)}, {"panoramas": len(panos)}

    return ctx.unit(f"render/chunk-{c:04d}", "render", "views", key, compute)


def load_views(ctx: RunContext, render_refs: list[ArtifactRef], view_ids: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Images (n, h, w, 3) uint8 and masks (n, h, w) bool of the n global views ``view_ids``, in that order."""
    cache: dict[int, dict] = {}
    images, masks = [], []
    for g in view_ids:
        p, v = divmod(g, N_VIEWS)
        c = p // PANOS_PER_CHUNK
        if c not in cache:
            cache[c], _ = ctx.store.read(render_refs[c])
        images.append(cache[c]["views"][p - c * PANOS_PER_CHUNK, v])
        masks.append(cache[c]["masks"][p - c * PANOS_PER_CHUNK, v])
    return np.stack(images), np.stack(masks)


def view_inputs(ctx: RunContext, images: np.ndarray, view_ids: list[int]) -> list[ViewInput]:
    """The predictor's inputs: one :class:`ViewInput` per image (n, h, w, 3) with its panorama, view index
    and timestamp (seconds)."""
    out = []
    for img, g in zip(images, view_ids):
        p, v = divmod(g, N_VIEWS)
        out.append(ViewInput(img, p, v, ctx.capture.panoramas[p].timestamp_s))
    return out


def chunks_of_views(view_ids) -> list[int]:
    """Sorted render-chunk indices that hold the global views ``view_ids``."""
    return sorted({(g // N_VIEWS) // PANOS_PER_CHUNK for g in view_ids})


def predict_views(ctx: RunContext, render_refs: list[ArtifactRef], view_ids: list[int]) -> BlockPrediction:
    """One predictor call on the n global views ``view_ids`` (one shared frame), validated, masks applied
    (masked pixels get zero confidence). Returns depth/conf (n, h', w'), K (n, 3, 3), T_block_cam (n, 4, 4)."""
    images, masks = load_views(ctx, render_refs, view_ids)
    with ctx.predict_lock:
        pred = ctx.predictor.predict(view_inputs(ctx, images, view_ids))
    pred.validate(len(view_ids))
    return pred.with_masks(masks)


# ---------------------------------------------------------------- predict
def predict_block(ctx: RunContext, block: Block, render_refs: list[ArtifactRef]) -> ArtifactRef:
    """Predict unit of ``block``: one feed-forward prediction of its views ``[start, stop)``.

    Args:
        block: the block (its global view range).
        render_refs: every render chunk's ref, by chunk index.
    Returns:
        Ref of the prediction arrays (rigor.pipeline.arrays): depth and conf (N, h', w') float32 (depth in
        block units, about metres), K (N, 3, 3) and T_block_cam (N, 4, 4) float64 camera-to-block poses,
        images (N, h', w', 3) uint8; N = block size in views.
    """
    ids = list(block.view_ids)
    key = unit_key("predict", PREDICT, ctx.cfg, ctx.predictor.identity,
                   [render_refs[c].key for c in chunks_of_views(ids)] + [str(ids)])

    def compute():
        pred = predict_views(ctx, render_refs, ids)
        arrays, attrs = prediction_to_arrays(pred)
        return arrays, attrs, {"views": len(ids), "shape": list(pred.depth.shape)}

    return ctx.unit(f"predict/block-{block.index:04d}", "predict", "prediction", key, compute)


def load_prediction(ctx: RunContext, ref: ArtifactRef) -> BlockPrediction:
    """The :class:`BlockPrediction` a predict or joint unit stored (checksums verified)."""
    arrays, attrs = ctx.store.read(ref)
    return prediction_from_arrays(arrays, attrs)
