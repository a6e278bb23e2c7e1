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
EVALUATE = StageDecl("2", (), __name__ + ".EVALUATE")
RUN_FILES = ("trajectory.tum", "frames.tum", "reconstruction.ply", "loops.csv", "rig_repair.csv")


def file_digest(path: Path) -> str:
    """sha256 hex digest of a file's bytes (read in 4 MiB chunks)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 22), b""):
            h.update(chunk)
    return h.hexdigest()


def floorplan_of(world: dict) -> tuple[str | None, float]:
    """The floor plan (PNG path) and its resolution (m/px) that a synthetic capture's world was built from,
    for the evaluation's floor-plan ROI: ``(None, 0.01)`` for other worlds, and when the plan file is no
    longer where the capture recorded it (then with a warning: the metrics are computed without the ROI).
    Floor-plan worlds record ``kind: floorplan``, ``plan`` and ``resolution_m`` (rigor.synthetic.floorplan)."""
    if world.get("kind") != "floorplan" or not world.get("plan"):
        return None, 0.01
    plan, res = str(world["plan"]), float(world.get("resolution_m", 0.01))
    if not Path(plan).is_file():
        log.warning("the capture's floor plan %s is not there: evaluating without the floor-plan ROI", plan)
        return None, res
    return plan, res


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

    plan, res = floorplan_of(gt.world or {})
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
