"""Stage units of the back end: sequential alignment, rig repair, pose graph, fusion. Each is declared by
its method module (``VERSION``, ``CONFIG_SECTIONS``); each ``read_*`` returns the unit's typed result."""
from __future__ import annotations

import hashlib
import tempfile

import numpy as np

import rigor.method.align as align_stage
import rigor.method.fuse.fusion as fuse_stage
import rigor.method.graph as graph_stage
import rigor.method.repair.rig_fit as repair_stage
from rigor.core.records import from_json, to_json
from rigor.io.store import ArtifactRef, canonical_json
from rigor.method.align import align_blocks
from rigor.method.blocks import Block
from rigor.method.fuse.fusion import StreamingFusion, owner_points
from rigor.method.graph import LoopEdge, chain, optimize_pose_graph
from rigor.method.graph_information import AlignEvidence
from rigor.method.repair.rig_fit import repair_block
from rigor.pipeline.context import RunContext
from rigor.pipeline.payloads import (AlignEdge, BlockRepairs, FuseAttrs, FusedCloud, PoseGraph,
                                     RepairDecisions, RepairRow)
from rigor.pipeline.stage_keys import stage_config, unit_key
from rigor.pipeline.units_front import load_prediction
from rigor.pipeline.units_loops import read_verification


def align_edge(ctx: RunContext, pair: tuple[Block, Block], k: int, pred_refs: list[ArtifactRef]) -> ArtifactRef:
    """Align unit of sequential edge ``k`` (1..K-1): the Sim(3) between blocks k-1 and k from their shared
    views, so that edge k runs as soon as block k is predicted (rigor/pipeline/schedule.py).

    Args:
        pair: blocks k-1 and k (not the whole list: a Prefect task visits its arguments, and a list of 1,338
            blocks made each of 1,337 such tasks 2x slower to run); ``k``: the edge; ``pred_refs``: the
            predictions of blocks k-1 and k.
    Returns:
        Ref whose attrs are one :class:`AlignEdge` (read the edges with :func:`read_alignment`); its ``S``
        maps block k's frame into block k-1's (block units).
    """
    a, b = pair
    key = unit_key("align", align_stage, ctx.cfg, None, [r.key for r in pred_refs],
                   extra={"edge": [[a.start, a.stop], [b.start, b.stop]]})
    cfg = stage_config(ctx.cfg, align_stage)

    def compute():
        res = align_blocks(load_prediction(ctx, pred_refs[0]), a, load_prediction(ctx, pred_refs[1]), b, cfg)
        return {}, to_json(AlignEdge(k, res.S, res)), {"edge": k, "bridged": not res.ok}

    return ctx.unit(f"align/edge-{k:04d}", "align", "alignment", key, compute)


def read_alignment(ctx: RunContext, refs: list[ArtifactRef]) -> list[AlignEdge]:
    """The align units' K-1 sequential edges (``refs`` in edge order), edge k (1..K-1) at position k-1."""
    return [from_json(AlignEdge, ctx.store.read(r)[1]) for r in refs]


def repair(ctx: RunContext, block: Block, pred_ref: ArtifactRef) -> ArtifactRef:
    """Repair unit of ``block``: rig fit and validated single-view repair of each of its complete panoramas.

    Returns:
        Ref of array ``T`` (N, 4, 4) float64 (the block's repaired camera-to-block poses, block units) and
        attrs :class:`RepairDecisions` (read the blocks' with :func:`read_repair`).
    """
    key = unit_key("repair", repair_stage, ctx.cfg, None, [pred_ref.key], extra={"views": [block.start, block.stop]})
    cfg = stage_config(ctx.cfg, repair_stage)

    def compute():
        res = repair_block(load_prediction(ctx, pred_ref), list(block.view_ids), cfg)
        rows = [RepairRow.of(block.index, d) for d in res.decisions]
        applied = sum(1 for r in rows if r.applied)
        return {"T": res.T_block_cam}, to_json(RepairDecisions(tuple(rows))), {"panoramas": len(rows),
                                                                              "applied": applied}

    return ctx.unit(f"repair/block-{block.index:04d}", "repair", "repair", key, compute)


def read_repair(ctx: RunContext, blocks: list[Block], refs: list[ArtifactRef]) -> BlockRepairs:
    """The repair units' poses (by block index) and decision rows (in block order)."""
    T, rows = {}, []
    for b, ref in zip(blocks, refs):
        arrays, attrs = ctx.store.read(ref)
        T[b.index] = arrays["T"]
        rows += list(from_json(RepairDecisions, attrs).decisions)
    return BlockRepairs(T, tuple(rows))


def graph(ctx: RunContext, align_refs: list[ArtifactRef], verify_refs: list[ArtifactRef],
          plan_ref: ArtifactRef | None = None, floors_ref: ArtifactRef | None = None) -> ArtifactRef:
    """Graph unit: the Sim(3) pose graph over the sequential edges (weighted by their alignment evidence) and
    the accepted loops (by their attachment residuals); docs/method.md, "Pose graph". With ``plan_ref`` (the
    localize unit, ``graph.floorplan_factors``) its plan factors enter too (docs/localization.md); with
    ``floors_ref`` (``scale.camera_height_m``) each block's floor gives its log-scale a prior (units_scale.py).

    Returns:
        Ref whose attrs are :class:`PoseGraph` (read with :func:`read_graph`): ``G`` (K Sim3, block k ->
        world = block 0's frame) and the sequential chain ``G_pre_loop``.
    """
    key = unit_key("graph", graph_stage, ctx.cfg, None, [r.key for r in align_refs] + [r.key for r in verify_refs]
                   + [r.key for r in (plan_ref, floors_ref) if r is not None])
    cfg = stage_config(ctx.cfg, graph_stage)

    def compute():
        edges = read_alignment(ctx, align_refs)
        seq = [e.S for e in edges]
        evidence = [AlignEvidence.from_result(e.diagnostics) for e in edges]
        loops = []
        for r in verify_refs:
            rec = read_verification(ctx, r)
            v = rec.verification
            if v.accepted and v.Z is not None:
                ids = {"pano_a": rec.candidate.pano_a, "pano_b": rec.candidate.pano_b}  # joins loops.csv
                loops.append(LoopEdge(v.block_a, v.block_b, v.Z, 1.0, ids, v.err_a_m, v.err_b_m))
        plan = None
        if plan_ref is not None:
            from rigor.pipeline.units_plan import read_localization

            plan = read_localization(ctx, plan_ref)[0].factors
        from rigor.pipeline.units_scale import read_floor_priors

        res = optimize_pose_graph(seq, loops, cfg, evidence, plan, read_floor_priors(ctx, floors_ref))
        record = PoseGraph(tuple(res.G), tuple(chain(seq)), res)
        kept = sum(1 for d in res.loops if d.kept)
        return {}, to_json(record), {"blocks": len(res.G), "loops": len(loops), "loops_kept": kept}

    return ctx.unit("graph", "graph", "graph", key, compute)


def read_graph(ctx: RunContext, ref: ArtifactRef) -> PoseGraph:
    """The graph unit's optimised and pre-loop block transforms and solver result."""
    return from_json(PoseGraph, ctx.store.read(ref)[1])


def graph_digest(ctx: RunContext, graph_ref: ArtifactRef) -> str:
    """Content digest of the optimised block transforms G (all that fuse reads from the graph), so that a
    change upstream which leaves G as it was (e.g. a threshold that flips no loop) reuses the cloud."""
    G = to_json(list(read_graph(ctx, graph_ref).G))
    return "G:" + hashlib.sha256(canonical_json(G).encode()).hexdigest()


def fuse(ctx: RunContext, blocks: list[Block], pred_refs: list[ArtifactRef], repair_refs: list[ArtifactRef],
         graph_ref: ArtifactRef) -> ArtifactRef:
    """Fuse unit: owner points of every block (repaired poses, moved by its ``G``), cleaned by occupancy.

    Returns:
        Ref of arrays ``points`` (M, 3) float32 world metres and ``colors`` (M, 3) uint8, attrs
        :class:`FuseAttrs` (read all with :func:`read_cloud`).
    """
    key = unit_key("fuse", fuse_stage, ctx.cfg, None,
                   [r.key for r in pred_refs] + [r.key for r in repair_refs] + [graph_digest(ctx, graph_ref)])
    cfg = stage_config(ctx.cfg, fuse_stage)

    def compute():
        G = read_graph(ctx, graph_ref).G
        rep = read_repair(ctx, blocks, repair_refs)
        with tempfile.TemporaryDirectory(dir=ctx.out_dir) as tmp:
            fusion = StreamingFusion(tmp)
            for b, ref in zip(blocks, pred_refs):
                p = load_prediction(ctx, ref)
                owned = range(b.own_start - b.start, b.own_stop - b.start)
                pts, cols = owner_points(p.depth, p.conf, p.K, rep.T_block_cam[b.index], p.images, owned,
                                         G[b.index], b.index, cfg)
                fusion.add(pts, cols)
            pts, cols, stats = fusion.finalize(cfg)
        return ({"points": pts.astype(np.float32), "colors": cols.astype(np.uint8)},
                to_json(FuseAttrs(stats)), {"points": int(len(pts))})

    return ctx.unit("fuse", "fuse", "cloud", key, compute)


def read_cloud(ctx: RunContext, ref: ArtifactRef) -> FusedCloud:
    """The fuse unit's cloud and its cleanup counts."""
    arrays, attrs = ctx.store.read(ref)
    return FusedCloud(arrays["points"], arrays["colors"], from_json(FuseAttrs, attrs).stats)
