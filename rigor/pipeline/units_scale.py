"""The floor units of ``scale.camera_height_m`` (``scale`` stage, rigor/method/scale.py).

- ``normalise`` (after each predict and joint unit, ``scale.normalise_predictions``): the prediction scaled by
  its own floor, so every later stage sees metric-sized blocks;
- ``floors`` (before the graph): each block's floor in its own frame, from its prediction and repaired
  poses. With ``scale.block_sigma_log`` > 0 the graph unit reads them as per-block log-scale priors
  (:func:`read_floor_priors`), in every graph solve (the plan-factor rounds too).
- ``scale`` (between graph and fuse, only with ``block_sigma_log`` = 0): one factor for the whole walk, the
  block transforms scaled about the world origin; its output is a :class:`PoseGraph` like the graph unit's,
  so fuse and the export read it in the graph's place (and fuse's key, built from the G it reads, follows).

Unset, neither unit runs and every key stays.
"""
from __future__ import annotations

import dataclasses

import numpy as np

import rigor.method.scale as scale_stage
from rigor.core.records import JsonRecord, from_json, to_json
from rigor.geometry.camera import backproject_depth
from rigor.geometry.sim3 import Sim3
from rigor.io.store import ArtifactRef
from rigor.method.blocks import Block
from rigor.method.graph_priors import ScalePriors
from rigor.method.scale import BlockFloor, block_floor, floor_priors, floor_scale, scaled, scaled_prediction
from rigor.pipeline.arrays import prediction_to_arrays
from rigor.pipeline.context import RunContext
from rigor.pipeline.payloads import PoseGraph
from rigor.pipeline.stage_keys import stage_config, unit_key
from rigor.pipeline.units_back import graph_digest, read_graph, read_repair
from rigor.pipeline.units_front import load_prediction


@dataclasses.dataclass(frozen=True)
class BlockFloors(JsonRecord):
    """The ``floors`` unit's record: one :class:`BlockFloor` per block (heights in block units)."""

    floors: tuple[BlockFloor, ...]


def block_samples(pred, T_block_cam: np.ndarray, owned: range, G: Sim3, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Points (M, 3) of a block's owned views on a ``stride`` pixel grid (positive depth and confidence) and
    the centres (M, 3) of the views that saw them, moved by ``G`` (identity: the block's own frame)."""
    pts, cen = [], []
    for v in owned:
        X = backproject_depth(pred.depth[v].astype(np.float64), pred.K[v], T_block_cam[v])[::stride, ::stride]
        ok = (pred.depth[v][::stride, ::stride] > 0) & (pred.conf[v][::stride, ::stride] > 0) & \
            np.isfinite(X).all(axis=-1)
        pts.append(G.apply(X[ok]))
        cen.append(np.broadcast_to(G.apply(T_block_cam[v, :3, 3]), (int(ok.sum()), 3)))
    return np.concatenate(pts), np.concatenate(cen)


def normalise(ctx: RunContext, pred_ref: ArtifactRef, name: str) -> ArtifactRef:
    """Normalise unit (``scale.normalise_predictions``): a predict or joint unit's prediction scaled by its
    own floor (all its views, its predicted poses) to the camera height; ``pred_ref`` itself when off or
    unset. Its arrays are a prediction like the predict unit's (read with ``load_prediction``)."""
    cfg = stage_config(ctx.cfg, scale_stage)
    if cfg.camera_height_m is None or not cfg.normalise_predictions:
        return pred_ref
    key = unit_key("normalise", scale_stage, ctx.cfg, None, [pred_ref.key])

    def compute():
        p = load_prediction(ctx, pred_ref)
        views = range(p.n_views)
        X, c = block_samples(p, p.T_block_cam, views, Sim3.identity(), cfg.stride_px)
        f = block_floor(0, X, c, p.T_block_cam[:, :3, 3], cfg)
        factor = float(cfg.camera_height_m) / f.height if np.isfinite(f.height) and f.height > 0 else 1.0
        arrays, attrs = prediction_to_arrays(scaled_prediction(p, factor))
        return arrays, attrs, {"factor": factor, "floor_found": bool(np.isfinite(f.height))}

    return ctx.unit(f"normalise/{name}", "scale", "prediction", key, compute)


def floors(ctx: RunContext, blocks: list[Block], pred_refs: list[ArtifactRef],
           repair_refs: list[ArtifactRef]) -> ArtifactRef:
    """Floors unit: every block's floor in its own frame.

    Returns:
        Ref whose attrs are :class:`BlockFloors` (read with :func:`read_floors`); the summary counts the blocks
        that found one and their median height (block units).
    """
    cfg = stage_config(ctx.cfg, scale_stage)
    key = unit_key("floors", scale_stage, ctx.cfg, None, [r.key for r in pred_refs] + [r.key for r in repair_refs])

    def compute():
        rep = read_repair(ctx, blocks, repair_refs)
        out = []
        for b, ref in zip(blocks, pred_refs):
            p = load_prediction(ctx, ref)
            owned = range(b.own_start - b.start, b.own_stop - b.start)
            T = rep.T_block_cam[b.index]
            X, c = block_samples(p, T, owned, Sim3.identity(), cfg.stride_px)
            out.append(block_floor(b.index, X, c, T[list(owned), :3, 3], cfg))
        h = [f.height for f in out if np.isfinite(f.height)]
        summary = {"blocks_with_floor": len(h), "median_height": float(np.median(h)) if h else None}
        return {}, to_json(BlockFloors(tuple(out))), summary

    return ctx.unit("floors", "scale", "floors", key, compute)


def read_floors(ctx: RunContext, ref: ArtifactRef) -> list[BlockFloor]:
    """The floors unit's per-block floors (block units)."""
    return list(from_json(BlockFloors, ctx.store.read(ref)[1]).floors)


def read_floor_priors(ctx: RunContext, ref: ArtifactRef | None) -> ScalePriors | None:
    """The graph's per-block scale priors from the floors unit (None without it, or with
    ``scale.block_sigma_log`` = 0); a :class:`rigor.method.scale.FloorNotFoundError` when too few floors."""
    cfg = stage_config(ctx.cfg, scale_stage)
    if ref is None or cfg.block_sigma_log <= 0:
        return None
    return floor_priors(read_floors(ctx, ref), cfg)


def scale(ctx: RunContext, floors_ref: ArtifactRef, graph_ref: ArtifactRef) -> ArtifactRef:
    """Scale unit (``block_sigma_log`` = 0): the graph's block transforms scaled by one factor.

    Returns:
        Ref whose attrs are a :class:`PoseGraph` (``G`` and ``G_pre_loop`` scaled about the world origin;
        read with :func:`rigor.pipeline.units_back.read_graph`); the unit summary holds the scale.
    """
    cfg = stage_config(ctx.cfg, scale_stage)
    key = unit_key("scale", scale_stage, ctx.cfg, None, [floors_ref.key, graph_digest(ctx, graph_ref)])

    def compute():
        pg = read_graph(ctx, graph_ref)
        fl = read_floors(ctx, floors_ref)
        fs = floor_scale(fl, cfg, [g.s for g in pg.G])
        G = scaled(list(pg.G), fs.scale)
        record = PoseGraph(tuple(G), tuple(scaled(list(pg.G_pre_loop), fs.scale)),
                           dataclasses.replace(pg.result, G=G))
        n_floor = sum(1 for f in fl if np.isfinite(f.height))
        summary = {"scale": fs.scale, "height_world": fs.height_world, "blocks_with_floor": n_floor}
        return {}, to_json(record), summary

    return ctx.unit("scale", "scale", "graph", key, compute)
