"""The evaluate unit: metrics of a finished run against the capture's own ground truth (synthetic captures).

Its key covers the run's output files and the ground-truth files by content, so an unchanged run reuses its
metrics and any change upstream (a threshold, a backend) re-evaluates.
"""
from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path

from rigor.io.store import make_key
from rigor.pipeline.context import RunContext

log = logging.getLogger(__name__)
VERSION = "1"
RUN_FILES = ("trajectory.tum", "reconstruction.ply", "loops.csv", "rig_repair.csv")


def file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()


def evaluate_against_capture(ctx: RunContext) -> dict | None:
    """Write OUT/eval/metrics.json when the capture carries ground truth; return the metrics as JSON."""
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
    key = make_key("evaluate", VERSION, {"floorplan": plan, "resolution_m": res}, None, inputs)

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
