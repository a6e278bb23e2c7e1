"""What report.html is drawn from (:class:`ReportInputs`, :class:`EvalOverlay`), gathered from the run's
typed results, its render artifacts and, when there is one, the evaluation against the capture's ground
truth. The report itself stays a pure function of these (rigor.pipeline.export.report)."""
from __future__ import annotations

import cv2
import numpy as np

from rigor.eval.association import associate
from rigor.eval.config import EvalConfig
from rigor.eval.registration import linspace_subsample
from rigor.eval.roi import read_floorplan
from rigor.eval.trajectory import pose_errors
from rigor.geometry.sim3 import Sim3
from rigor.geometry.views import N_VIEWS
from rigor.io.store import ArtifactRef
from rigor.io.tum import read_tum
from rigor.pipeline.context import RunContext
from rigor.pipeline.export.report import EvalOverlay, LoopCard, ReportInputs
from rigor.pipeline.export.outputs import TRUTH_COLUMNS
from rigor.pipeline.units_eval import floorplan_of
from rigor.pipeline.units_front import load_views

CLOUD_BUDGET = 60_000    # points drawn in the cloud views (evenly spaced subsample of the fused cloud)
THUMB_HEIGHT_PX = 72     # loop cards' view thumbnails
BEST_REJECTED = 3        # rejected candidates shown beside every accepted one
TABLE_COLUMNS = ("pano_a", "pano_b", "shift", "score", "accepted", "reasons", "graph_kept", "graph_reason")


def chosen_loops(rows: list[dict]) -> list[dict]:
    """The loops.csv rows the report shows as cards: every accepted candidate, then the
    :data:`BEST_REJECTED` best-scored rejected ones."""
    accepted = [r for r in rows if r.get("accepted")]
    rejected = sorted((r for r in rows if not r.get("accepted")), key=lambda r: -float(r["score"]))
    return accepted + rejected[:BEST_REJECTED]


def thumbnails(ctx: RunContext, render_refs: list[ArtifactRef], pano: int) -> np.ndarray:
    """The four rendered views of panorama ``pano``, resized to :data:`THUMB_HEIGHT_PX`: (4, h, w, 3) uint8."""
    images, _ = load_views(ctx, render_refs, [N_VIEWS * pano + v for v in range(N_VIEWS)])
    h, w = images.shape[1:3]
    size = (max(1, round(w * THUMB_HEIGHT_PX / h)), THUMB_HEIGHT_PX)
    return np.stack([cv2.resize(im, size, interpolation=cv2.INTER_AREA) for im in images])


def loop_cards(ctx: RunContext, render_refs: list[ArtifactRef], rows: list[dict]) -> list[LoopCard]:
    """One :class:`LoopCard` per :func:`chosen_loops` row."""
    cards = []
    for r in chosen_loops(rows):
        reason = r.get("graph_reason") if r.get("accepted") and r.get("graph_reason") else r.get("reasons")
        cards.append(LoopCard(int(r["pano_a"]), int(r["pano_b"]), float(r["score"]), int(r["shift"]),
                              bool(r.get("accepted")), str(reason or ""), thumbnails(ctx, render_refs, r["pano_a"]),
                              thumbnails(ctx, render_refs, r["pano_b"])))
    return cards


def report_inputs(ctx: RunContext, summary: dict, rows: list[dict], centres: np.ndarray, cloud: np.ndarray,
                  render_refs: list[ArtifactRef], notices: list[str]) -> ReportInputs:
    """Everything report.html shows before the evaluation. ``centres`` (P, 3) panorama centres and ``cloud``
    (N, 3) fused points, both in the run's world (y-down)."""
    loops = [(int(r["pano_a"]), int(r["pano_b"]), bool(r["accepted"])) for r in rows if r.get("verified")]
    return ReportInputs(
        title=f"rigor reconstruction — {ctx.capture.root}", notices=notices, summary=summary,
        centres=np.asarray(centres, np.float64), loops=loops, cloud=linspace_subsample(cloud, CLOUD_BUDGET),
        repair_stats=[{k: summary[k] for k in ("rig_eligible", "rig_accepted", "repairs_applied")}],
        loop_rows=[{k: r.get(k) for k in TABLE_COLUMNS + TRUTH_COLUMNS} for r in rows],
        loop_cards=loop_cards(ctx, render_refs, rows))


def eval_overlay(ctx: RunContext, report: ReportInputs, metrics: dict) -> EvalOverlay | None:
    """The evaluation's view of the run in the GT frame: per-pose errors with the same association and
    rigid fit as metrics.json, the centres after that fit, the cloud after the registration and the floor
    plan of a floor-plan capture. None for a capture without ground truth."""
    gt = ctx.capture.ground_truth
    if gt is None or not metrics or not metrics.get("trajectory"):
        return None
    cfg = EvalConfig()
    est = read_tum(ctx.out_dir / "reconstruction" / "trajectory.tum")
    ref = read_tum(ctx.capture.gt_path(gt.trajectory))
    assoc = associate(est.timestamps_s, est.positions, ref.timestamps_s, ref.positions, cfg.association)
    S = Sim3.from_json(metrics["trajectory"]["S_gt_est_se3"])
    reg = metrics.get("registration")
    cloud = Sim3.from_json(reg["S_gt_rec"]).apply(report.cloud) if reg else None
    plan_path, res = floorplan_of(gt.world or {})
    plan = (read_floorplan(plan_path), res) if plan_path else None
    return EvalOverlay(pose_errors(assoc, S, cfg.trajectory), S.apply(report.centres), cloud, plan)
