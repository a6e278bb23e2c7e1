"""Drive one reconstruction: prepare the context, run the recipe's units on a schedule, export.

``run_recipe(ctx, launch)`` is shared by the direct runner (``launch`` None: a pool of threads) and the Prefect
flow (``flows/reconstruct.py`` passes a launcher that submits each unit as a task). The recipe submits every
unit with its inputs to a :class:`~rigor.pipeline.schedule.Scheduler`, which starts each one as soon as its
inputs exist (``schedule.mode = pipelined``) or stage by stage (``barrier``).
"""
from __future__ import annotations

import logging
from functools import partial

from rigor.pipeline.context import RunContext
from rigor.pipeline.export import collect_results, export_outputs, write_run_report
from rigor.pipeline.localize import write_localization
from rigor.pipeline.prepare import record_backends
from rigor.pipeline.schedule import DEVICE_SLOTS, Launch, Scheduler, thread_launcher
from rigor.pipeline.units_back import align_edge, fuse, graph, repair
from rigor.pipeline.units_eval import evaluate_against_capture
from rigor.pipeline.units_front import blocks_of, chunks_of_views, n_chunks, predict_block, render_chunk
from rigor.pipeline.units_scale import floors, normalise, scale
from rigor.pipeline.units_loops import describe_chunk, jobs_from, joint_predict, retrieve, verify
from rigor.pipeline.units_plan import localize

log = logging.getLogger(__name__)


def run_recipe(ctx: RunContext, launch: Launch | None = None, plan=None) -> dict:
    """Run every unit (reusing what the store has), write the run directory's outputs and, for a capture
    with ground truth, evaluate. With ``plan`` (:class:`rigor.pipeline.units_plan.PlanSpec`) the walk is also
    localized in the floor plan (``OUT/localization/``; plan factors with ``graph.floorplan_factors``).
    Returns ``{"summary": ..., "metrics": ... | None, "localization": ... | None}``."""
    ctx.check_backends()
    record_backends(ctx)
    close = None
    if launch is None:
        launch, close = thread_launcher(ctx.cfg.schedule.cpu_workers + DEVICE_SLOTS)
    sched = Scheduler(launch, ctx.cfg.schedule.cpu_workers, ctx.cfg.schedule.mode == "barrier", ctx.progress,
                      ctx.cfg.schedule.batch_units)
    try:
        result = _run_units(ctx, sched, plan)
    except BaseException as exc:
        ctx.runlog.finish_run("failed", f"{type(exc).__name__}: {exc}")
        raise
    finally:
        if close is not None:
            close()
    ctx.runlog.finish_run("completed")
    return result


def _run_units(ctx: RunContext, sched: Scheduler, plan=None) -> dict:
    """The recipe: render, [describe], predict, [normalise], align, repair, [retrieve, joint, verify], [floors], graph,
    [scale], fuse, [localize, graph with plan factors, fuse], then export from the typed results and evaluate
    (report.html rewritten with the metrics)."""
    blocks, run = blocks_of(ctx), sched.submit

    def chunks(view_ids) -> dict:  # the render units a prediction reads, by chunk index
        return {c: renders[c] for c in chunks_of_views(view_ids)}

    loops = ctx.cfg.retrieval.mode != "none"
    normalised = ctx.cfg.scale.camera_height_m is not None and ctx.cfg.scale.normalise_predictions
    renders = [run("render", partial(render_chunk, ctx), c) for c in range(n_chunks(ctx))]
    sched.barrier()
    # descriptors first: retrieval, hence the joint predictions, can then start while blocks are predicted
    descs = [run("describe", partial(describe_chunk, ctx), c, r) for c, r in enumerate(renders)] if loops else []
    sched.barrier()
    preds = [run("predict", partial(predict_block, ctx), b, chunks(b.view_ids)) for b in blocks]
    if normalised:  # each prediction scaled by its own floor before every later stage
        preds = [run("normalise", partial(normalise, ctx), p, f"block-{b.index:04d}", after=p)
                 for b, p in zip(blocks, preds)]
    sched.barrier()
    aligns = [run("align", partial(align_edge, ctx), (blocks[k - 1], blocks[k]), k, [preds[k - 1], preds[k]])
              for k in range(1, len(blocks))]
    sched.barrier()
    repairs = [run("repair", partial(repair, ctx), b, p, after=p) for b, p in zip(blocks, preds)]  # block by block
    sched.barrier()
    cands, verifies = [], []
    if loops:
        retrieved = run("retrieve", partial(retrieve, ctx), descs, after=descs[-1])  # ahead of align / repair
        cands, jobs = jobs_from(ctx, sched.result(retrieved), blocks)
        # a joint prediction and its verification come right after the later of the job's two blocks, so they
        # run while the next blocks are predicted, not after the last one
        later = [preds[max(j.block_a.index, j.block_b.index)] for j in jobs]
        joints = [run("joint", partial(joint_predict, ctx), j, chunks(list(range(*j.range_a)) + list(range(*j.range_b))),
                      after=p) for j, p in zip(jobs, later)]
        if normalised:
            joints = [run("normalise", partial(normalise, ctx), r, f"joint-{n:04d}", after=r)
                      for n, r in enumerate(joints)]
        sched.barrier()
        verifies = [run("verify", partial(verify, ctx), j, r, {i: preds[i] for i in (j.block_a.index, j.block_b.index)},
                        after=p) for j, r, p in zip(jobs, joints, later)]
        sched.barrier()
    floor_node = priors = None
    if ctx.cfg.scale.camera_height_m is not None:  # metric scale from the floor: per-block graph priors
        floor_node = run("floors", partial(floors, ctx), blocks, preds, repairs)
        priors = floor_node if ctx.cfg.scale.block_sigma_log > 0 else None
    graph_node = run("graph", partial(graph, ctx), aligns, verifies, None, priors)
    if floor_node is not None and priors is None:  # or one factor after the graph
        graph_node = run("scale", partial(scale, ctx), floor_node, graph_node)
    fuse_node = run("fuse", partial(fuse, ctx), blocks, preds, repairs, graph_node)
    loc_node = None
    if plan is not None:  # docs/localization.md: fit the first graph's walk, then (optionally) plan factors
        loc_node = first = run("localize", partial(localize, ctx, plan), blocks, preds, repairs, graph_node, fuse_node)
        for r in range(ctx.cfg.localize.plan_rounds if ctx.cfg.graph.floorplan_factors else 0):
            if r:  # block fits again from the last graph, in the first round's map frame
                loc_node = run("localize", partial(localize, ctx, plan), blocks, preds, repairs, graph_node,
                               fuse_node, first)
            graph_node = run("graph", partial(graph, ctx), aligns, verifies, loc_node, priors)
        if ctx.cfg.graph.floorplan_factors:
            fuse_node = run("fuse", partial(fuse, ctx), blocks, preds, repairs, graph_node)
    fuse_ref = sched.result(fuse_node)
    sched.wait_all()
    refs = [[sched.result(n) for n in nodes] for nodes in (preds, aligns, repairs, verifies, renders)]
    results = collect_results(ctx, blocks, refs[0], refs[1], refs[2], sched.result(graph_node), fuse_ref, cands,
                              refs[3], refs[4])
    report = export_outputs(ctx, results)
    loc = (write_localization(ctx, plan, sched.result(loc_node), sched.result(graph_node))
           if loc_node is not None else None)
    metrics = sched.result(run("evaluate", partial(evaluate_against_capture, ctx)))
    if metrics is not None:
        write_run_report(ctx, ctx.out_dir / "reconstruction" / "report.html", report, metrics)
    return {"summary": report.summary, "metrics": metrics, "localization": loc}
