"""Drive one reconstruction: prepare the context, run the recipe's units in dependency order, export.

``run_recipe(ctx, mapper)`` is shared by the direct runner (``mapper = serial_mapper``) and the Prefect flow
(``flows/reconstruct.py`` passes a mapper that submits each unit as a task). A mapper takes
``(stage, fn, list_of_argument_tuples)`` and returns the results in order.
"""
from __future__ import annotations

import logging
from functools import partial
from typing import Callable

from rigor.pipeline.context import RunContext
from rigor.pipeline.export import collect_results, export_outputs, write_run_report
from rigor.pipeline.localize import write_localization
from rigor.pipeline.prepare import record_backends
from rigor.pipeline.units_back import align, fuse, graph, repair
from rigor.pipeline.units_eval import evaluate_against_capture
from rigor.pipeline.units_front import blocks_of, n_chunks, predict_block, render_chunk
from rigor.pipeline.units_loops import describe_chunk, jobs_from, joint_predict, retrieve, verify
from rigor.pipeline.units_plan import localize

log = logging.getLogger(__name__)
Mapper = Callable[[str, Callable, list[tuple]], list]


def serial_mapper(ctx: RunContext) -> Mapper:
    """The direct runner's mapper: each unit in order, in this process, reporting progress."""
    def run(stage: str, fn: Callable, arg_list: list[tuple]) -> list:
        out = []
        for i, args in enumerate(arg_list):
            out.append(fn(*args))
            if ctx.progress:
                ctx.progress(stage, i + 1, len(arg_list))
        return out
    return run


def run_recipe(ctx: RunContext, mapper: Mapper | None = None, plan=None) -> dict:
    """Run every unit (reusing what the store has), write the run directory's outputs and, for a capture
    with ground truth, evaluate. With ``plan`` (:class:`rigor.pipeline.units_plan.PlanSpec`) the walk is also
    localized in the floor plan (``OUT/localization/``; plan factors with ``graph.floorplan_factors``).
    Returns ``{"summary": ..., "metrics": ... | None, "localization": ... | None}``."""
    mapper = mapper or serial_mapper(ctx)
    ctx.check_backends()
    record_backends(ctx)
    try:
        result = _run_units(ctx, mapper, plan)
    except BaseException as exc:
        ctx.runlog.finish_run("failed", f"{type(exc).__name__}: {exc}")
        raise
    ctx.runlog.finish_run("completed")
    return result


def _run_units(ctx: RunContext, mapper: Mapper, plan=None) -> dict:
    """The recipe: render, predict, align, repair, [describe, retrieve, joint, verify], graph, fuse, then
    export from the typed results and evaluate (report.html rewritten with the metrics)."""
    blocks = blocks_of(ctx)
    render_refs = mapper("render", partial(render_chunk, ctx), [(c,) for c in range(n_chunks(ctx))])
    pred_refs = mapper("predict", partial(predict_block, ctx), [(b, render_refs) for b in blocks])
    align_ref = mapper("align", partial(align, ctx), [(blocks, pred_refs)])[0]
    repair_ref = mapper("repair", partial(repair, ctx), [(blocks, pred_refs)])[0]
    cands, verify_refs = [], []
    if ctx.cfg.retrieval.mode != "none":
        desc_refs = mapper("describe", partial(describe_chunk, ctx), [(c, r) for c, r in enumerate(render_refs)])
        retrieve_ref = mapper("retrieve", partial(retrieve, ctx), [(desc_refs,)])[0]
        cands, jobs = jobs_from(ctx, retrieve_ref, blocks)
        joint_refs = mapper("joint", partial(joint_predict, ctx), [(j, render_refs) for j in jobs])
        verify_refs = mapper("verify", partial(verify, ctx), [(j, r, pred_refs) for j, r in zip(jobs, joint_refs)])
    graph_ref = mapper("graph", partial(graph, ctx), [(align_ref, verify_refs)])[0]
    fuse_ref = mapper("fuse", partial(fuse, ctx), [(blocks, pred_refs, repair_ref, graph_ref)])[0]
    loc_ref = None
    if plan is not None:  # docs/localization.md: fit the first graph's walk, then (optionally) plan factors
        loc_ref = first = mapper("localize", partial(localize, ctx, plan),
                                 [(blocks, pred_refs, repair_ref, graph_ref, fuse_ref)])[0]
        for r in range(ctx.cfg.localize.plan_rounds if ctx.cfg.graph.floorplan_factors else 0):
            if r:  # block fits again from the last graph, in the first round's map frame
                loc_ref = mapper("localize", partial(localize, ctx, plan),
                                 [(blocks, pred_refs, repair_ref, graph_ref, fuse_ref, first)])[0]
            graph_ref = mapper("graph", partial(graph, ctx), [(align_ref, verify_refs, loc_ref)])[0]
        if ctx.cfg.graph.floorplan_factors:
            fuse_ref = mapper("fuse", partial(fuse, ctx), [(blocks, pred_refs, repair_ref, graph_ref)])[0]
    results = collect_results(ctx, blocks, pred_refs, align_ref, repair_ref, graph_ref, fuse_ref, cands, verify_refs)
    report = export_outputs(ctx, results)
    loc = write_localization(ctx, plan, loc_ref, graph_ref) if loc_ref is not None else None
    metrics = mapper("evaluate", partial(evaluate_against_capture, ctx), [()])[0]
    if metrics is not None:
        write_run_report(ctx, ctx.out_dir / "reconstruction" / "report.html", report, metrics)
    return {"summary": report.summary, "metrics": metrics, "localization": loc}
