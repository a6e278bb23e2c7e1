"""Write the run directory (architecture.md §7) from the stage artifacts, atomically: everything goes to
``OUT/reconstruction.partial`` first and replaces ``OUT/reconstruction`` only when complete."""
from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import numpy as np

from rigor.io.ply import write_ply
from rigor.pipeline.export.outputs import (TRUTH_COLUMNS, candidate_truth, loop_rows, panorama_poses, view_poses,
                                          write_csv, write_pose_files)
from rigor.pipeline.units_back import read_transforms
from rigor.pipeline.context import RunContext
from rigor.pipeline.units_loops import read_verification
from rigor.pipeline.units_front import load_prediction
from rigor.pipeline.export.report import loop_graph_svg, trajectory_svg, write_report

log = logging.getLogger(__name__)


def simulated_notice(identity: dict) -> str | None:
    if identity.get("kind") == "simulated" or identity.get("simulated"):
        return ("PREDICTIONS WERE SIMULATED FROM GROUND TRUTH (simulated predictor): these numbers measure the "
                "method's machinery under a synthetic error model, not a real network.")
    return None


def export_outputs(ctx: RunContext, blocks, pred_refs, align_ref, repair_ref, graph_ref, fuse_ref,
                   cands, verify_refs) -> dict:
    out = ctx.out_dir / "reconstruction.partial"
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    G = read_transforms(ctx, graph_ref)
    rep, rep_attrs = ctx.store.read(repair_ref)
    T_rep = {b.index: rep[f"T_{b.index:04d}"] for b in blocks}
    n_views = 4 * ctx.capture.n_panoramas
    T_views = view_poses(blocks, T_rep, G, n_views)
    K_views = np.empty((n_views, 3, 3))
    for b, ref in zip(blocks, pred_refs):
        K = load_prediction(ctx, ref).K
        K_views[b.own_start:b.own_stop] = K[b.own_start - b.start:b.own_stop - b.start]
    write_pose_files(out, ctx.capture, T_views, K_views)
    verifications = [read_verification(ctx, r)[1] for r in verify_refs]
    n_accepted = sum(1 for v in verifications if v["verification"]["accepted"])
    if n_accepted:
        pre = view_poses(blocks, T_rep, read_transforms(ctx, graph_ref, "G_pre_loop"), n_views)
        write_pose_files(out, ctx.capture, pre, K_views, suffix="_pre_loop")
        np.savetxt(out / "camera_poses_pre_loop.txt", pre.reshape(-1, 16), fmt="%.9g")
    truth = candidate_truth(ctx.capture, [(c.pano_a, c.pano_b) for c in cands])
    rows = loop_rows([c.to_json() for c in cands], verifications, truth)
    write_csv(out / "loops.csv", rows, last=TRUTH_COLUMNS)
    write_csv(out / "rig_repair.csv", rep_attrs["decisions"])
    cloud, _ = ctx.store.read(fuse_ref)
    write_ply(out / "reconstruction.ply", cloud["points"], cloud["colors"])
    _, align_attrs = ctx.store.read(align_ref)
    bridged = [e for e in align_attrs["edges"] if not e["diagnostics"].get("ok", True)]
    for e in bridged:
        log.warning("sequential edge %d-%d had no usable overlap: bridged (%s)", e["k"] - 1, e["k"],
                    e["diagnostics"].get("reason", ""))
    decisions = rep_attrs["decisions"]
    summary = {"panoramas": ctx.capture.n_panoramas, "views": n_views, "blocks": len(blocks),
               "points": int(len(cloud["points"])), "loop_candidates": len(cands),
               "loops_verified": len(verifications), "loops_accepted": n_accepted,
               "repairs_applied": sum(1 for d in decisions if d.get("applied")),
               "rig_eligible": sum(1 for d in decisions if d.get("eligible")),
               "rig_accepted": sum(1 for d in decisions if d.get("accepted")),
               "sequential_edges_bridged": len(bridged), "preset": ctx.cfg.preset,
               "predictor": ctx.predictor.identity.get("kind", "?")}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    centres = panorama_poses(T_views)[:, :3, 3]
    loops = [(v["candidate"]["pano_a"], v["candidate"]["pano_b"], v["verification"]["accepted"]) for v in verifications]
    block_loops = [(v["verification"]["block_a"], v["verification"]["block_b"], v["verification"]["accepted"])
                   for v in verifications]
    ctx.report_inputs = {
        "title": f"rigor reconstruction — {ctx.capture.root}",
        "notices": [n for n in [simulated_notice(ctx.predictor.identity)] if n], "summary": summary,
        "trajectory": trajectory_svg(centres, loops), "graph": loop_graph_svg(len(blocks), block_loops),
        "repair_stats": [{k: summary[k] for k in ("rig_eligible", "rig_accepted", "repairs_applied")}],
        "loop_rows": [{k: r.get(k) for k in ("pano_a", "pano_b", "shift", "score", "accepted", "reasons")
                       + TRUTH_COLUMNS} for r in rows]}
    write_run_report(ctx, out / "report.html", None)
    final = ctx.out_dir / "reconstruction"
    old = ctx.out_dir / "reconstruction.old"
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        final.rename(old)
    out.rename(final)
    shutil.rmtree(old, ignore_errors=True)
    return summary


def write_run_report(ctx: RunContext, path: Path, metrics: dict | None) -> None:
    """(Re)write report.html from the inputs the export gathered, with the evaluation when there is one."""
    write_report(path, **ctx.report_inputs, timings=ctx.runlog.stage_timings(), metrics=metrics)
