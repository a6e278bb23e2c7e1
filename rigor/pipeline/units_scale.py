"""The scale unit (``scale`` stage, rigor/method/scale.py): between graph and fuse, when
``scale.camera_height_m`` is set, the block transforms scaled so the cameras stand that high above the floor.

Its key covers the predictions, the repaired poses and the graph's G by content, and its output is a
:class:`PoseGraph` like the graph unit's, so fuse and the export read it in the graph's place (and fuse's
key, built from the G it reads, follows the scale). Unset, the unit does not run and every key stays.
"""
from __future__ import annotations

import dataclasses

import numpy as np

import rigor.method.scale as scale_stage
from rigor.core.records import to_json
from rigor.geometry.camera import backproject_depth
from rigor.io.store import ArtifactRef
from rigor.method.blocks import Block
from rigor.method.scale import block_floor, floor_scale, scaled
from rigor.pipeline.context import RunContext
from rigor.pipeline.payloads import PoseGraph
from rigor.pipeline.stage_keys import stage_config, unit_key
from rigor.pipeline.units_back import graph_digest, read_graph, read_repair
from rigor.pipeline.units_front import load_prediction


def block_samples(pred, T_block_cam: np.ndarray, owned: range, G, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """World points (M, 3) of a block's owned views on a ``stride`` pixel grid (positive depth and
    confidence) and the world centres (M, 3) of the views that saw them."""
    pts, cen = [], []
    for v in owned:
        X = backproject_depth(pred.depth[v].astype(np.float64), pred.K[v], T_block_cam[v])[::stride, ::stride]
        ok = (pred.depth[v][::stride, ::stride] > 0) & (pred.conf[v][::stride, ::stride] > 0) & \
            np.isfinite(X).all(axis=-1)
        pts.append(G.apply(X[ok]))
        cen.append(np.broadcast_to(G.apply(T_block_cam[v, :3, 3]), (int(ok.sum()), 3)))
    return np.concatenate(pts), np.concatenate(cen)


def scale(ctx: RunContext, blocks: list[Block], pred_refs: list[ArtifactRef], repair_refs: list[ArtifactRef],
          graph_ref: ArtifactRef) -> ArtifactRef:
    """Scale unit; returns ``graph_ref`` itself when ``scale.camera_height_m`` is unset.

    Returns:
        Ref whose attrs are a :class:`PoseGraph` (``G`` and ``G_pre_loop`` scaled about the world origin;
        read with :func:`rigor.pipeline.units_back.read_graph`); the unit summary holds the scale.
    """
    cfg = stage_config(ctx.cfg, scale_stage)
    if cfg.camera_height_m is None:
        return graph_ref
    key = unit_key("scale", scale_stage, ctx.cfg, None,
                   [r.key for r in pred_refs] + [r.key for r in repair_refs] + [graph_digest(ctx, graph_ref)])

    def compute():
        pg = read_graph(ctx, graph_ref)
        rep = read_repair(ctx, blocks, repair_refs)
        floors = []
        for b, ref in zip(blocks, pred_refs):
            p = load_prediction(ctx, ref)
            owned = range(b.own_start - b.start, b.own_stop - b.start)
            T = rep.T_block_cam[b.index]
            X, c = block_samples(p, T, owned, pg.G[b.index], cfg.stride_px)
            own_c = pg.G[b.index].apply(T[list(owned), :3, 3])
            floors.append(block_floor(b.index, X, c, own_c, cfg))
        fs = floor_scale(floors, cfg)
        G = scaled(list(pg.G), fs.scale)
        record = PoseGraph(tuple(G), tuple(scaled(list(pg.G_pre_loop), fs.scale)),
                           dataclasses.replace(pg.result, G=G))
        n_floor = sum(1 for f in floors if np.isfinite(f.height))
        summary = {"scale": fs.scale, "height_world": fs.height_world, "blocks_with_floor": n_floor}
        return {}, to_json(record), summary

    return ctx.unit("scale", "scale", "graph", key, compute)
