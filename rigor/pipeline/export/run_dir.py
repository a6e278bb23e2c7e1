"""Write the run directory (docs/architecture.md §7) from the units' typed results, atomically: everything goes to
``OUT/reconstruction.partial`` first and replaces ``OUT/reconstruction`` only when complete."""
from __future__ import annotations

import json
import logging
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rigor.core.records import to_json
from rigor.geometry.views import N_VIEWS
from rigor.io.ply import write_ply
from rigor.io.store import ArtifactRef
from rigor.method.blocks import Block
from rigor.method.loops.retrieval import LoopCandidate
from rigor.pipeline.context import RunContext
from rigor.pipeline.export.outputs import (candidate_truth, loop_rows, panorama_poses, view_poses,
                                          write_csv, write_pose_files)
from rigor.pipeline.export.report import ReportInputs, write_report
from rigor.pipeline.export.report_data import eval_overlay, report_inputs
from rigor.pipeline.payloads import AlignEdge, BlockRepairs, FusedCloud, PoseGraph, VerifiedLoop
from rigor.pipeline.units_back import read_alignment, read_cloud, read_graph, read_repair
from rigor.pipeline.units_front import load_prediction
from rigor.pipeline.units_loops import read_verification

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class RunResults:
    """Every unit result the run directory is written from. ``K_views`` (4P, 3, 3) float64: each view's
    intrinsics at the prediction resolution, from its owner block."""

    blocks: list[Block]
    K_views: np.ndarray
    alignment: list[AlignEdge]
    repair: BlockRepairs
    graph: PoseGraph
    cloud: FusedCloud
    candidates: list[LoopCandidate]
    verifications: list[VerifiedLoop]
    render_refs: list[ArtifactRef]


def simulated_notice(identity: dict) -> str | None:
    """The report's warning for a simulated predictor (``identity`` its backend identity), else None."""
    if identity.get("kind") == "simulated" or identity.get("simulated"):
        return ("PREDICTIONS WERE SIMULATED FROM GROUND TRUTH (simulated predictor): these numbers measure the "
                "method's machinery under a synthetic error model, not a real network.")
    return None


def collect_results(ctx: RunContext, blocks: list[Block], pred_refs: list[ArtifactRef], align_refs: list[ArtifactRef],
                    repair_refs: list[ArtifactRef], graph_ref: ArtifactRef, fuse_ref: ArtifactRef,
                    cands: list[LoopCandidate], verify_refs: list[ArtifactRef],
                    render_refs: list[ArtifactRef]) -> RunResults:
    """Read every unit's typed result from the store (``cands``: the retrieved candidates, best first;
    ``render_refs``: the render chunks, read for the report's loop views)."""
    K_views = np.empty((N_VIEWS * ctx.capture.n_panoramas, 3, 3))
    for b, ref in zip(blocks, pred_refs):
        K = load_prediction(ctx, ref).K
        K_views[b.own_start:b.own_stop] = K[b.own_start - b.start:b.own_stop - b.start]
    return RunResults(blocks, K_views, read_alignment(ctx, align_refs), read_repair(ctx, blocks, repair_refs),
                      read_graph(ctx, graph_ref), read_cloud(ctx, fuse_ref), list(cands),
                      [read_verification(ctx, r) for r in verify_refs], list(render_refs))


def export_outputs(ctx: RunContext, res: RunResults) -> ReportInputs:
    """Write ``OUT/reconstruction/`` (docs/outputs.md) from ``res``; returns what report.html shows, so the
    report can be rewritten with the evaluation (:func:`write_run_report`); its ``summary`` is summary.json."""
    out = ctx.out_dir / "reconstruction.partial"
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    T_rep = res.repair.T_block_cam
    n_views = len(res.K_views)
    T_views = view_poses(res.blocks, T_rep, list(res.graph.G), n_views)
    write_pose_files(out, ctx.capture, T_views, res.K_views)
    n_accepted = sum(1 for v in res.verifications if v.verification.accepted)
    if n_accepted:
        pre = view_poses(res.blocks, T_rep, list(res.graph.G_pre_loop), n_views)
        write_pose_files(out, ctx.capture, pre, res.K_views, suffix="_pre_loop")
        np.savetxt(out / "camera_poses_pre_loop.txt", pre.reshape(-1, 16), fmt="%.9g")
    truth = candidate_truth(ctx.capture, [(c.pano_a, c.pano_b) for c in res.candidates], panorama_poses(T_views))
    rows = loop_rows(res.candidates, res.verifications, list(res.graph.result.loops), truth)
    write_csv(out / "loops.csv", rows)
    write_csv(out / "rig_repair.csv", [to_json(r) for r in res.repair.rows])
    write_ply(out / "reconstruction.ply", res.cloud.points, res.cloud.colors)
    bridged = [e for e in res.alignment if not e.diagnostics.ok]
    for e in bridged:
        log.warning("sequential edge %d-%d had no usable overlap: bridged (%s)", e.k - 1, e.k, e.diagnostics.reason)
    summary = run_summary(ctx, res, n_accepted, len(bridged))
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    notices = [n for n in [simulated_notice(ctx.predictor.identity)] if n]
    report = report_inputs(ctx, summary, rows, panorama_poses(T_views)[:, :3, 3], res.cloud.points,
                           res.render_refs, notices)
    write_report(out / "report.html", report, timings=ctx.runlog.stage_timings(), metrics=None)
    _publish(out, ctx.out_dir / "reconstruction")
    return report


def run_summary(ctx: RunContext, res: RunResults, n_accepted: int, n_bridged: int) -> dict:
    """summary.json (a published layout: these keys in this order)."""
    rows = res.repair.rows
    return {"panoramas": ctx.capture.n_panoramas, "views": len(res.K_views), "blocks": len(res.blocks),
            "points": int(len(res.cloud.points)), "loop_candidates": len(res.candidates),
            "loops_verified": len(res.verifications), "loops_accepted": n_accepted,
            "loops_in_graph": sum(1 for d in res.graph.result.loops if d.kept),
            "repairs_applied": sum(1 for r in rows if r.applied), "rig_eligible": sum(1 for r in rows if r.eligible),
            "rig_accepted": sum(1 for r in rows if r.accepted), "sequential_edges_bridged": n_bridged,
            "preset": ctx.cfg.preset, "predictor": ctx.predictor.identity.get("kind", "?")}


def _publish(partial: Path, final: Path) -> None:
    """Replace ``final`` by the complete ``partial`` directory (the old one is moved aside, then removed)."""
    old = final.with_name(final.name + ".old")
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        final.rename(old)
    partial.rename(final)
    shutil.rmtree(old, ignore_errors=True)


def write_run_report(ctx: RunContext, path: Path, report: ReportInputs, metrics: dict | None) -> None:
    """(Re)write report.html from ``report`` (what :func:`export_outputs` returned), the stage timings so
    far and the evaluation's metrics JSON with its overlay (ground truth, errors) when there is one."""
    overlay = eval_overlay(ctx, report, metrics) if metrics else None
    write_report(path, report, timings=ctx.runlog.stage_timings(), metrics=metrics, overlay=overlay)
