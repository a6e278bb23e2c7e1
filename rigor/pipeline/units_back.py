"""Stage units of the back end: sequential alignment, rig repair, pose graph, fusion."""
from __future__ import annotations

import hashlib
import tempfile

import numpy as np

from rigor.method.align import align_blocks
from rigor.method.blocks import Block
from rigor.method.fuse.fusion import StreamingFusion, owner_points
from rigor.geometry.sim3 import Sim3
from rigor.io.store import ArtifactRef, canonical_json, make_key
from rigor.pipeline.context import RunContext
from rigor.pipeline.units_loops import read_verification
from rigor.pipeline.units_front import VERSIONS, cfg_json, load_prediction
from rigor.method.graph import LoopEdge, optimize_pose_graph
from rigor.method.graph_information import AlignEvidence
from rigor.method.repair.rig_fit import repair_block


def align(ctx: RunContext, blocks: list[Block], pred_refs: list[ArtifactRef]) -> ArtifactRef:
    key = make_key("align", VERSIONS["align"], {"align": cfg_json(ctx.cfg.align)}, None, [r.key for r in pred_refs])

    def compute():
        edges = []
        prev = load_prediction(ctx, pred_refs[0])
        for k in range(1, len(blocks)):
            nxt = load_prediction(ctx, pred_refs[k])
            res = align_blocks(prev, blocks[k - 1], nxt, blocks[k], ctx.cfg.align)
            edges.append({"k": k, "S": res.S.to_json(), "diagnostics": res.to_json()})
            prev = nxt
        bad = sum(1 for e in edges if not e["diagnostics"].get("ok", True))
        return {}, {"edges": edges}, {"edges": len(edges), "bridged": bad}

    return ctx.unit("align", "align", "alignment", key, compute)


def repair(ctx: RunContext, blocks: list[Block], pred_refs: list[ArtifactRef]) -> ArtifactRef:
    key = make_key("repair", VERSIONS["repair"], {"repair": cfg_json(ctx.cfg.repair)}, None, [r.key for r in pred_refs])

    def compute():
        arrays, rows = {}, []
        for b, ref in zip(blocks, pred_refs):
            res = repair_block(load_prediction(ctx, ref), list(b.view_ids), ctx.cfg.repair)
            arrays[f"T_{b.index:04d}"] = res.T_block_cam
            rows += [{"block": b.index, **d.to_row()} for d in res.decisions]
        applied = sum(1 for r in rows if r.get("applied"))
        return arrays, {"decisions": rows}, {"panorama_blocks": len(rows), "applied": applied}

    return ctx.unit("repair", "repair", "repair", key, compute)


def graph(ctx: RunContext, align_ref: ArtifactRef, verify_refs: list[ArtifactRef]) -> ArtifactRef:
    key = make_key("graph", VERSIONS["graph"], {"graph": cfg_json(ctx.cfg.graph)}, None,
                   [align_ref.key] + [r.key for r in verify_refs])

    def compute():
        _, attrs = ctx.store.read(align_ref)
        seq = [Sim3.from_json(e["S"]) for e in attrs["edges"]]
        evidence = [AlignEvidence.from_diagnostics(e["diagnostics"]) for e in attrs["edges"]]
        loops = []
        for r in verify_refs:
            v, v_attrs = read_verification(ctx, r)
            if v.accepted and v.Z is not None:
                cand = v_attrs["candidate"]
                ids = {"pano_a": cand["pano_a"], "pano_b": cand["pano_b"]}  # joins the decision to loops.csv
                loops.append(LoopEdge(v.block_a, v.block_b, v.Z, 1.0, ids, v.err_a_m, v.err_b_m))
        res = optimize_pose_graph(seq, loops, ctx.cfg.graph, evidence)
        chained = [Sim3.identity()]
        for S in seq:
            chained.append(chained[-1] @ S)
        kept = sum(1 for d in res.loops if d.kept)
        return {}, {"G": [g.to_json() for g in res.G], "G_pre_loop": [g.to_json() for g in chained],
                    "result": res.to_json()}, {"blocks": len(res.G), "loops": len(loops), "loops_kept": kept}

    return ctx.unit("graph", "graph", "graph", key, compute)


def read_transforms(ctx: RunContext, graph_ref: ArtifactRef, which: str = "G") -> list[Sim3]:
    _, attrs = ctx.store.read(graph_ref)
    return [Sim3.from_json(d) for d in attrs[which]]


def graph_digest(ctx: RunContext, graph_ref: ArtifactRef) -> str:
    """Content digest of the optimised block transforms G (all that fuse reads from the graph), so that a
    change upstream which leaves G as it was (e.g. a threshold that flips no loop) reuses the cloud."""
    _, attrs = ctx.store.read(graph_ref)
    return "G:" + hashlib.sha256(canonical_json(attrs["G"]).encode()).hexdigest()


def fuse(ctx: RunContext, blocks: list[Block], pred_refs, repair_ref: ArtifactRef, graph_ref: ArtifactRef) -> ArtifactRef:
    key = make_key("fuse", VERSIONS["fuse"], {"fusion": cfg_json(ctx.cfg.fusion)}, None,
                   [r.key for r in pred_refs] + [repair_ref.key, graph_digest(ctx, graph_ref)])

    def compute():
        G = read_transforms(ctx, graph_ref)
        rep, _ = ctx.store.read(repair_ref)
        with tempfile.TemporaryDirectory(dir=ctx.out_dir) as tmp:
            fusion = StreamingFusion(tmp)
            for b, ref in zip(blocks, pred_refs):
                p = load_prediction(ctx, ref)
                owned = range(b.own_start - b.start, b.own_stop - b.start)
                pts, cols = owner_points(p.depth, p.conf, p.K, rep[f"T_{b.index:04d}"], p.images, owned,
                                         G[b.index], b.index, ctx.cfg.fusion)
                fusion.add(pts, cols)
            pts, cols, stats = fusion.finalize(ctx.cfg.fusion)
        return ({"points": pts.astype(np.float32), "colors": cols.astype(np.uint8)},
                {"stats": stats}, {"points": int(len(pts))})

    return ctx.unit("fuse", "fuse", "cloud", key, compute)
