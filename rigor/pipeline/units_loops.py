"""Stage units of loop closure: describe (per chunk), retrieve, joint prediction and verification (per job).
describe and joint are backend stages (their code is the backend, whose identity enters the key); their
declarations live here. Retrieve and verify are declared by their method modules."""
from __future__ import annotations

import numpy as np

import rigor.method.loops.retrieval as retrieve_stage
import rigor.method.loops.verify as verify_stage
from rigor.core.records import from_json, to_json
from rigor.geometry.views import N_VIEWS
from rigor.io.store import ArtifactRef
from rigor.method.blocks import Block
from rigor.method.loops.jobs import LoopJob, loop_jobs
from rigor.method.loops.retrieval import LoopCandidate
from rigor.method.loops.verify import verify_loop
from rigor.pipeline.arrays import prediction_to_arrays
from rigor.pipeline.context import RunContext
from rigor.pipeline.payloads import Candidates, VerifiedLoop
from rigor.pipeline.stage_keys import StageDecl, stage_config, unit_key
from rigor.pipeline.units_front import PREDICT, chunks_of_views, load_prediction, predict_views

DESCRIBE = StageDecl("1", ("descriptor",), __name__ + ".DESCRIBE")
JOINT = StageDecl("1", PREDICT.sections, __name__ + ".JOINT")


def describe_chunk(ctx: RunContext, c: int, render_ref: ArtifactRef) -> ArtifactRef:
    """Describe unit of render chunk ``c``: one global descriptor per view.

    Returns:
        Ref of array ``desc`` (n, 4, D) float32, one L2-normalised row per view of the chunk's n panoramas.
    """
    key = unit_key("describe", DESCRIBE, ctx.cfg, ctx.descriptor.identity, [render_ref.key])

    def compute():
        arrays, _ = ctx.store.read(render_ref)
        v = arrays["views"]
        desc = ctx.descriptor.describe(v.reshape((-1,) + v.shape[2:])).astype(np.float32)
        return {"desc": desc.reshape(v.shape[0], N_VIEWS, -1)}, {}, {"panoramas": int(v.shape[0]), "dim": int(desc.shape[1])}

    return ctx.unit(f"describe/chunk-{c:04d}", "describe", "descriptors", key, compute)


def retrieve(ctx: RunContext, desc_refs: list[ArtifactRef]) -> ArtifactRef:
    """Retrieve unit: loop candidates over every panorama pair (``retrieval.mode`` cyclic or single_view),
    within the verification budget (``retrieval.max_per_window``).

    Args:
        desc_refs: every describe unit's ref, by chunk index (together (P, 4, D) descriptors).
    Returns:
        Ref whose attrs are :class:`Candidates` (read with :func:`read_candidates`), best first.
    """
    key = unit_key("retrieve", retrieve_stage, ctx.cfg, None, [r.key for r in desc_refs])
    cfg = stage_config(ctx.cfg, retrieve_stage)

    def compute():
        desc = np.concatenate([ctx.store.read(r)[0]["desc"] for r in desc_refs])
        cands = retrieve_stage.retrieve(desc, cfg)
        return {}, to_json(Candidates(tuple(cands))), {"candidates": len(cands)}

    return ctx.unit("retrieve", "retrieve", "candidates", key, compute)


def read_candidates(ctx: RunContext, ref: ArtifactRef) -> list[LoopCandidate]:
    """The retrieve unit's loop candidates, best first."""
    return list(from_json(Candidates, ctx.store.read(ref)[1]).candidates)


def jobs_from(ctx: RunContext, retrieve_ref: ArtifactRef, blocks: list[Block]) -> tuple[list[LoopCandidate],
                                                                                          list[LoopJob]]:
    """The retrieved candidates and the verification jobs made of them (``verify.window_views``,
    ``verify.loops_per_block_pair``); the jobs' windows enter the joint and verify keys as view ids."""
    cands = read_candidates(ctx, retrieve_ref)
    return cands, loop_jobs(cands, blocks, ctx.cfg.verify)


def job_name(job: LoopJob) -> str:
    """Unit name suffix of a job: its blocks and panoramas, e.g. ``b0003-b0021-p10-p95``."""
    return f"b{job.block_a.index:04d}-b{job.block_b.index:04d}-p{job.candidate.pano_a}-p{job.candidate.pano_b}"


def joint_predict(ctx: RunContext, job: LoopJob, render_refs: list[ArtifactRef]) -> ArtifactRef:
    """Joint unit of ``job``: one prediction of window a's views then window b's, in one frame J.

    Returns:
        Ref of the prediction arrays (as :func:`~rigor.pipeline.units_front.predict_block`), N = the two
        windows' views (``verify.window_views`` each, fewer at a block's edge), poses camera-to-J.
    """
    ids = list(range(*job.range_a)) + list(range(*job.range_b))
    key = unit_key("joint", JOINT, ctx.cfg, ctx.predictor.identity,
                   [render_refs[c].key for c in chunks_of_views(ids)] + [str(ids)])

    def compute():
        arrays, attrs = prediction_to_arrays(predict_views(ctx, render_refs, ids))
        return arrays, attrs, {"views": len(ids)}

    return ctx.unit(f"joint/{job_name(job)}", "joint", "prediction", key, compute)


def verify(ctx: RunContext, job: LoopJob, joint_ref: ArtifactRef, pred_refs: list[ArtifactRef]) -> ArtifactRef:
    """Verify unit of ``job``: attach both sides of the joint prediction to their blocks, gate the loop.

    Args:
        job: the candidate, its blocks and windows.
        joint_ref: the job's joint prediction; ``pred_refs``: every block's prediction, by block index.
    Returns:
        Ref whose attrs are :class:`VerifiedLoop` (read with :func:`read_verification`): the decision, the
        loop measurement ``Z`` (block a's frame -> block b's, block units) and every diagnostic.
    """
    a, b = job.block_a.index, job.block_b.index
    key = unit_key("verify", verify_stage, ctx.cfg, None, [joint_ref.key, pred_refs[a].key, pred_refs[b].key],
                   extra={"job": [list(job.range_a), list(job.range_b)]})
    cfg = stage_config(ctx.cfg, verify_stage)

    def compute():
        res = verify_loop(job, load_prediction(ctx, joint_ref), load_prediction(ctx, pred_refs[a]),
                          load_prediction(ctx, pred_refs[b]), cfg)
        record = VerifiedLoop(res, job.candidate, job.range_a, job.range_b)
        return {}, to_json(record), {"accepted": res.accepted}

    return ctx.unit(f"verify/{job_name(job)}", "verify", "verification", key, compute)


def read_verification(ctx: RunContext, ref: ArtifactRef) -> VerifiedLoop:
    """The verify unit's record: its :class:`LoopVerification`, candidate and view ranges."""
    return from_json(VerifiedLoop, ctx.store.read(ref)[1])
