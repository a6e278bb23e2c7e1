"""Benchmark: the loop gate's own false-accept rate on a synthetic capture (issue 15 item 4).

Usage::

    python bench/gate_false_accepts.py CAPTURE --run RUN_DIR --out BENCH_DIR \\
        [--set retrieval.mean_threshold=0.55 ...] [--variant NAME=KEY=VALUE[,KEY=VALUE] ...] [--max-jobs N]

``RUN_DIR`` is a finished ``rigor run`` of ``CAPTURE`` (e.g. ``--preset fast``): its effective config and
artifact store are reused, so renders, block predictions and descriptors come from the cache. ``--set``
changes that config before retrieval (lower thresholds let more wrong pairs reach verification). Every
cross-block candidate is verified (no per-block-pair limit): its joint prediction is a cached unit of the
run's store, then each gate variant (``verify.*`` overrides on the current cross-side defaults; default
``reference`` = ``structure_check`` off and ``structure`` = the current default) runs ``verify_loop`` on the
same joint prediction. Truth: the GT distance of the two panoramas (``rigor.eval.loop_truth``) and whether
the simulator hallucinated the joint placement (windows that share no surface). Rates per variant:
false-accept = accepted with GT distance > 1.5 m / candidates with GT distance > 3 m; true-accept =
accepted with GT distance <= 1.5 m / those; and the same for the cross-side check alone (no
``cross_side_*`` reason), which the other checks otherwise hide.
Writes ``BENCH_DIR/candidates.csv`` and ``BENCH_DIR/summary.json`` and prints the summary.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import machine  # noqa: E402
from rigor.config import RigorConfig, deep_merge, dotted_to_nested  # noqa: E402
from rigor.eval.loop_truth import loop_truth  # noqa: E402
from rigor.io.tum import read_tum  # noqa: E402
from rigor.method.loops.jobs import loop_jobs  # noqa: E402
from rigor.method.loops.retrieval import LoopCandidate  # noqa: E402
from rigor.method.loops.verify import verify_loop  # noqa: E402
from rigor.pipeline.prepare import prepare_run  # noqa: E402
from rigor.pipeline.units_front import blocks_of, load_prediction, n_chunks, predict_block, render_chunk  # noqa: E402
from rigor.pipeline.units_loops import describe_chunk, joint_predict, retrieve  # noqa: E402

FAR_M, NEAR_M = 3.0, 1.5
CROSS_COLUMNS = ("overlap_ab", "overlap_ba", "mutual_median_m", "n_structure_a", "n_structure_b",
                 "structure_overlap_ab", "structure_overlap_ba")
DEFAULT_VARIANTS = {"reference": {"verify.cross_side.structure_check": False}, "structure": {}}


def parse_sets(items: list[str]) -> dict:
    out = {}
    for item in items:
        k, v = item.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def parse_variants(items: list[str]) -> dict[str, dict]:
    if not items:
        return DEFAULT_VARIANTS
    out = {}
    for item in items:
        name, _, sets = item.partition("=")
        out[name] = parse_sets([s for s in sets.split(",") if s])
    return out


def with_overrides(cfg: RigorConfig, over: dict) -> RigorConfig:
    return RigorConfig.model_validate(deep_merge(cfg.model_dump(mode="json"), dotted_to_nested(over)))


def jobs_and_refs(ctx, max_jobs: int | None):
    """Every cross-block job of the (re-)retrieved candidates, best score first, and the block predictions."""
    blocks = blocks_of(ctx)
    render_refs = [render_chunk(ctx, c) for c in range(n_chunks(ctx))]
    pred_refs = [predict_block(ctx, b, render_refs) for b in blocks]
    desc_refs = [describe_chunk(ctx, c, r) for c, r in enumerate(render_refs)]
    _, attrs = ctx.store.read(retrieve(ctx, desc_refs))
    cands = [LoopCandidate.from_json(d) for d in attrs["candidates"]]
    jobs = loop_jobs(cands, blocks, ctx.cfg.verify.model_copy(update={"loops_per_block_pair": 10**6}))
    return jobs[:max_jobs] if max_jobs else jobs, render_refs, pred_refs, len(cands)


def rates(rows: list[dict], name: str) -> dict:
    acc = [r for r in rows if r[f"{name}_accepted"]]
    far = [r for r in rows if r["gt_distance_m"] > FAR_M]
    near = [r for r in rows if r["gt_distance_m"] <= NEAR_M]
    false_acc = [r for r in acc if r["gt_distance_m"] > NEAR_M]
    true_acc = [r for r in acc if r["gt_distance_m"] <= NEAR_M]
    halluc = [r for r in rows if r["hallucinated"]]
    cross_ok = [r for r in rows if "cross_side" not in r[f"{name}_reasons"]]  # the cross-side check alone
    return {"accepted": len(acc), "false_accepts": len(false_acc), "true_accepts": len(true_acc),
            "false_accept_rate": _ratio(false_acc, far), "true_accept_rate": _ratio(true_acc, near),
            "accepted_hallucinated": sum(1 for r in acc if r["hallucinated"]),
            "hallucinated_accept_rate": _ratio([r for r in acc if r["hallucinated"]], halluc),
            "cross_side_pass_far": sum(1 for r in cross_ok if r["gt_distance_m"] > FAR_M),
            "cross_side_pass_rate_far": _ratio([r for r in cross_ok if r["gt_distance_m"] > FAR_M], far),
            "cross_side_pass_rate_near": _ratio([r for r in cross_ok if r["gt_distance_m"] <= NEAR_M], near),
            "cross_side_pass_hallucinated": sum(1 for r in cross_ok if r["hallucinated"]),
            "ms_per_verification": sum(r[f"{name}_ms"] for r in rows) / len(rows) if rows else None}


def _ratio(part: list, whole: list) -> float | None:
    return len(part) / len(whole) if whole else None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("capture")
    ap.add_argument("--run", required=True, type=Path, help="finished rigor run of CAPTURE (config + store)")
    ap.add_argument("--out", required=True, type=Path, help="benchmark directory (its own run.json)")
    ap.add_argument("--set", action="append", default=[], help="config override before retrieval")
    ap.add_argument("--variant", action="append", default=[], help="NAME=verify.KEY=VALUE[,...] gate variant")
    ap.add_argument("--max-jobs", type=int, default=None, help="verify only the best-scored N candidates")
    args = ap.parse_args()
    run = json.loads((args.run / "run.json").read_text())
    run["config"]["verify"].pop("cross_side", None)  # the variants set the gate; the run's may predate fields
    cfg = with_overrides(RigorConfig.model_validate(run["config"]), parse_sets(args.set))
    variants = parse_variants(args.variant)
    ctx = prepare_run(args.capture, args.out, cfg, run["store"], force=True)
    jobs, render_refs, pred_refs, n_cands = jobs_and_refs(ctx, args.max_jobs)
    gt = ctx.capture.ground_truth
    traj = read_tum(ctx.capture.gt_path(gt.trajectory))
    truth = loop_truth([(j.candidate.pano_a, j.candidate.pano_b) for j in jobs], ctx.capture.timestamps(),
                       traj.timestamps_s, traj.positions)
    cfgs = {name: with_overrides(cfg, over) for name, over in variants.items()}
    rows = []
    for i, (job, t) in enumerate(zip(jobs, truth)):
        joint = load_prediction(ctx, joint_predict(ctx, job, render_refs))
        pa, pb = load_prediction(ctx, pred_refs[job.block_a.index]), load_prediction(ctx, pred_refs[job.block_b.index])
        row = {"pano_a": job.candidate.pano_a, "pano_b": job.candidate.pano_b, "score": job.candidate.score,
               "gt_distance_m": t.gt_distance_m,
               "hallucinated": any(not r["shares_surfaces"] for r in joint.info.get("joint", []))}
        for name, vcfg in cfgs.items():
            t0 = time.perf_counter()
            res = verify_loop(job, joint, pa, pb, vcfg)
            row[f"{name}_ms"] = 1000 * (time.perf_counter() - t0)
            row[f"{name}_accepted"] = res.accepted
            row[f"{name}_reasons"] = ";".join(res.reasons)
            row.update({f"{name}_{k}": res.cross_side.get(k) for k in CROSS_COLUMNS})
        rows.append(row)
        print(f"  {i + 1}/{len(jobs)} {row['pano_a']}<->{row['pano_b']} gt {t.gt_distance_m:.1f} m "
              + " ".join(f"{n}={'A' if row[f'{n}_accepted'] else '-'}" for n in cfgs), file=sys.stderr)
    summary = {"machine": machine(), "capture": str(args.capture), "set": args.set, "candidates": n_cands,
               "jobs": len(jobs), "near": sum(r["gt_distance_m"] <= NEAR_M for r in rows),
               "far": sum(r["gt_distance_m"] > FAR_M for r in rows),
               "hallucinated": sum(r["hallucinated"] for r in rows),
               "variants": {n: {"overrides": variants[n], **rates(rows, n)} for n in cfgs}}
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "candidates.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["pano_a"])
        w.writeheader()
        w.writerows(rows)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
