"""Stage units of loop closure: describe (per chunk), retrieve, joint prediction and verification (per job)."""
from __future__ import annotations

import numpy as np

from rigor.method.blocks import Block
from rigor.io.store import ArtifactRef
from rigor.method.loops.jobs import LoopJob, loop_jobs
from rigor.pipeline.arrays import prediction_from_arrays, prediction_to_arrays
from rigor.pipeline.context import RunContext
from rigor.pipeline.stage_keys import StageDecl, stage_config, unit_key
from rigor.pipeline.units_front import PREDICT, chunks_of_views, load_prediction, predict_views
import rigor.method.loops.retrieval as retrieve_stage
import rigor.method.loops.verify as verify_stage
from rigor.method.loops.retrieval import LoopCandidate, cyclic_candidates, single_view_candidates
from rigor.method.loops.verify import LoopVerification, verify_loop

# Backend stages: their code is the backend (its identity enters the key), their declaration lives here.
DESCRIBE = StageDecl("1", ("descriptor",), __name__ + ".DESCRIBE")
JOINT = StageDecl("1", PREDICT.sections, __name__ + ".JOINT")


def describe_chunk(ctx: RunContext, c: int, render_ref: ArtifactRef) -> ArtifactRef:
    key = unit_key("describe", DESCRIBE, ctx.cfg, ctx.descriptor.identity, [render_ref.key])

    def compute():
        arrays, _ = ctx.store.read(render_ref)
        v = arrays["views"]
        desc = ctx.descriptor.describe(v.reshape((-1,) + v.shape[2:])).astype(np.float32)
        return {"desc": desc.reshape(v.shape[0], 4, -1)}, {}, {"panoramas": int(v.shape[0]), "dim": int(desc.shape[1])}

    return ctx.unit(f"describe/chunk-{c:04d}", "describe", "descriptors", key, compute)


def retrieve(ctx: RunContext, desc_refs: list[ArtifactRef]) -> ArtifactRef:
    key = unit_key("retrieve", retrieve_stage, ctx.cfg, None, [r.key for r in desc_refs])
    cfg = stage_config(ctx.cfg, retrieve_stage)

    def compute():
        desc = np.concatenate([ctx.store.read(r)[0]["desc"] for r in desc_refs])
        if cfg.mode == "cyclic":
            cands = cyclic_candidates(desc, cfg)
        else:
            cands = single_view_candidates(desc.reshape(-1, desc.shape[-1]), cfg)
        return {}, {"candidates": [c.to_json() for c in cands]}, {"candidates": len(cands)}

    return ctx.unit("retrieve", "retrieve", "candidates", key, compute)


def jobs_from(ctx: RunContext, retrieve_ref: ArtifactRef, blocks: list[Block]) -> tuple[list, list[LoopJob]]:
    _, attrs = ctx.store.read(retrieve_ref)
    cands = [LoopCandidate.from_json(d) for d in attrs["candidates"]]
    return cands, loop_jobs(cands, blocks, ctx.cfg.verify)


def job_name(job: LoopJob) -> str:
    return f"b{job.block_a.index:04d}-b{job.block_b.index:04d}-p{job.candidate.pano_a}-p{job.candidate.pano_b}"


def joint_predict(ctx: RunContext, job: LoopJob, render_refs: list[ArtifactRef]) -> ArtifactRef:
    ids = list(range(*job.range_a)) + list(range(*job.range_b))
    key = unit_key("joint", JOINT, ctx.cfg, ctx.predictor.identity,
                   [render_refs[c].key for c in chunks_of_views(ids)] + [str(ids)])

    def compute():
        arrays, attrs = prediction_to_arrays(predict_views(ctx, render_refs, ids))
        return arrays, attrs, {"views": len(ids)}

    return ctx.unit(f"joint/{job_name(job)}", "joint", "prediction", key, compute)


def verify(ctx: RunContext, job: LoopJob, joint_ref: ArtifactRef, pred_refs: list[ArtifactRef]) -> ArtifactRef:
    a, b = job.block_a.index, job.block_b.index
    key = unit_key("verify", verify_stage, ctx.cfg, None, [joint_ref.key, pred_refs[a].key, pred_refs[b].key],
                   extra={"job": [list(job.range_a), list(job.range_b)]})
    cfg = stage_config(ctx.cfg, verify_stage)  # only the sections verify declares

    def compute():
        res = verify_loop(job, load_prediction(ctx, joint_ref), load_prediction(ctx, pred_refs[a]),
                          load_prediction(ctx, pred_refs[b]), cfg)
        return {}, {"verification": res.to_json(), "candidate": job.candidate.to_json(),
                    "range_a": list(job.range_a), "range_b": list(job.range_b)}, {"accepted": res.accepted}

    return ctx.unit(f"verify/{job_name(job)}", "verify", "verification", key, compute)


def read_verification(ctx: RunContext, ref: ArtifactRef) -> tuple[LoopVerification, dict]:
    _, attrs = ctx.store.read(ref)
    return LoopVerification.from_json(attrs["verification"]), attrs
