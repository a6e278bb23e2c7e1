"""The evaluate unit: metrics of a finished run against the capture's own ground truth (synthetic captures).

Its key covers the run's output files and the ground-truth files by content, so an unchanged run reuses its
metrics and any change upstream (a threshold, a backend) re-evaluates.
"""
from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path

from rigor.pipeline.context import RunContext
from rigor.pipeline.stage_keys import StageDecl, unit_key

log = logging.getLogger(__name__)
# Reads no RigorConfig section: its parameters (floor plan, resolution) come from the capture's ground truth.
EVALUATE = StageDecl("1", (), __name__ + ".EVALUATE")
RUN_FILES = ("trajectory.tum", "reconstruction.ply", "loops.csv", "rig_repair.csv")


def file_digest(path: Path) -> str:
    """sha256 hex digest of a file's bytes (read in 4 MiB chunks)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()


def evaluate_against_capture(ctx: RunContext) -> dict | None:
    """Evaluate unit: metrics of ``OUT/reconstruction/`` against the capture's own ground truth.

    Returns:
        None for a capture without ground truth; else the metrics JSON (docs/evaluation.md: ATE/RPE in
        metres, cloud distances in metres, fractions), also written to ``OUT/eval/metrics.json``.
    """
    gt = ctx.capture.ground_truth
    if gt is None:
        return None
    from rigor.eval.evaluate import evaluate_run, to_strict_json

    world = gt.world or {}
    plan = world.get("floorplan")
    res = world.get("floorplan_resolution_m", 0.01)
    rec = ctx.out_dir / "reconstruction"
    inputs = [file_digest(rec / f) for f in RUN_FILES]
    inputs += [file_digest(ctx.capture.gt_path(gt.trajectory)), file_digest(ctx.capture.gt_path(gt.cloud))]
    key = unit_key("evaluate", EVALUATE, ctx.cfg, None, inputs, extra={"floorplan": plan, "resolution_m": res})

    def compute():
        metrics = evaluate_run(ctx.out_dir, ctx.capture.gt_path(gt.trajectory),
                               gt_cloud=ctx.capture.gt_path(gt.cloud), floorplan=plan, floorplan_resolution_m=res)
        return {}, {"metrics": to_strict_json(metrics.to_json())}, {}

    ref = ctx.unit("evaluate", "evaluate", "metrics", key, compute)
    doc = ctx.store.read(ref)[1]["metrics"]
    out = ctx.out_dir / "eval"
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / ".metrics.json.tmp"
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(out / "metrics.json")
    return doc
