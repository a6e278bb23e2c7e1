"""Joint loop verification (paper §3.5; the authors' code): attach each side of one joint prediction to its
block, form the loop measurement, gate it.

A joint prediction covers the views of window a then window b in one frame J. ``H_a = S_a_J`` maps J into
block a's (unaligned) frame, ``H_b = S_b_J`` likewise; the loop edge ``Z = H_b H_a^-1 = S_b_a`` maps block
a's frame into block b's. Sides are rig-repaired first (their acceptance ratio enters the gate). By default
the targets carry their own validated repairs and views the rig fit marks inconsistent but cannot repair are
left out of the attachment (``verify.attach_target``, ``verify.attach_consistent_only``; the reference
attaches every view to the unrepaired blocks). The cross-side check compares the two sides' points in J
(every view), with no registration.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from rigor.config import RigorConfig
from rigor.core.prediction import BlockPrediction
from rigor.core.records import JsonRecord, null_as
from rigor.geometry.camera import backproject_depth
from rigor.geometry.sim3 import Sim3
from rigor.geometry.views import N_VIEWS
from rigor.method.align import block_correspondences
from rigor.method.blocks import Block
from rigor.method.loops.cross_side import cross_side_check, even_indices
from rigor.method.loops.gate import gate_loop
from rigor.method.loops.jobs import LoopJob
from rigor.method.repair.rig_fit import RepairResult, repair_block
from rigor.method.sim3_fit import AlignmentError, irls_sim3

# Stage declaration (rigor/pipeline/stage_keys.py): bump VERSION when the output changes; the unit key
# covers every config section listed here, and the unit hands verify_loop a config with only these.
VERSION = "5"  # 5: the attachment's correspondences examine an evenly spaced sample first (align 3)
CONFIG_SECTIONS = ("verify", "align", "repair")


@dataclass(frozen=True)
class LoopVerification(JsonRecord):
    """Outcome of one candidate: the measurement ``Z`` (block a -> block b) and every diagnostic. In JSON a
    failed attachment's infinite error (read back as inf) and NaN scale or acceptance become null."""

    block_a: int
    block_b: int
    accepted: bool
    reasons: tuple[str, ...]
    Z: Sim3 | None
    err_a_m: float = field(metadata=null_as(math.inf))
    err_b_m: float = field(metadata=null_as(math.inf))
    scale: float
    rig_acceptance_a: float
    rig_acceptance_b: float
    cross_side: dict = field(default_factory=dict)
    separation_m: float = field(default=math.nan, metadata=null_as(math.nan))


def pano_separation(job: LoopJob, joint: BlockPrediction, S_a_J: Sim3 | None) -> float:
    """Distance of the candidate's two panoramas (view 0 centres) in the joint frame J, in block a's units
    when side a's attachment ``S_a_J`` exists (else J's); NaN when a panorama's view 0 is not in the job."""
    ids = job.view_ids
    a, b = N_VIEWS * job.candidate.pano_a, N_VIEWS * job.candidate.pano_b
    if a not in ids or b not in ids:
        return math.nan
    d = float(np.linalg.norm(joint.T_block_cam[ids.index(a), :3, 3] - joint.T_block_cam[ids.index(b), :3, 3]))
    return d * (float(S_a_J.s) if S_a_J is not None else 1.0)


def world_points(pred: BlockPrediction, T: np.ndarray) -> np.ndarray:
    """(N, h, w, 3) points of every view with poses ``T`` (N, 4, 4)."""
    return np.stack([backproject_depth(pred.depth[i], pred.K[i], T[i]) for i in range(pred.n_views)])


def preselected_points(pred: BlockPrediction, T: np.ndarray, limit: int) -> tuple[np.ndarray, np.ndarray]:
    """Points (M, 3) float64 (frame of ``T``) and confidences (M,) of only the pixels the cross-side check
    preselects: ``even_indices(N h w, limit)`` over the flattened (view, row, column) grid, i.e. the rows
    ``world_points(pred, T).reshape(-1, 3)[idx]`` (same formula as ``backproject_depth``; equal up to float
    rounding) without back-projecting the other ~90 % of the pixels (the bulk of a verification's time)."""
    n, h, w = pred.depth.shape
    idx = even_indices(n * h * w, limit)
    v, r, c = np.unravel_index(idx, (n, h, w))
    d = pred.depth.reshape(-1)[idx].astype(np.float64)
    out = np.empty((len(idx), 3))
    bounds = np.searchsorted(v, np.arange(n + 1))  # idx is sorted, so each view is one run
    for k in range(n):
        sl = slice(bounds[k], bounds[k + 1])
        pix = np.stack([c[sl], r[sl], np.ones(sl.stop - sl.start)], axis=1).astype(np.float64)
        X_cam = (pix @ np.linalg.inv(pred.K[k]).T) * d[sl, None]
        out[sl] = X_cam @ T[k, :3, :3].T + T[k, :3, 3]
    return out, pred.conf.reshape(-1)[idx]


def consistent_views(rep: RepairResult, view_ids: Sequence[int], repaired: bool) -> np.ndarray:
    """(N,) bool: False for views the rig fit marks inconsistent and the used poses leave broken.

    All four views of an eligible panorama whose fit abstained; the candidate view of a three-view fit
    unless its repair was applied and the repaired poses are used (``repaired``). Views of ineligible
    (partial) panoramas count as consistent: nothing is known about them."""
    ids = np.asarray(view_ids, dtype=np.int64)
    ok = np.ones(len(ids), dtype=bool)
    for d in rep.decisions:
        if not d.eligible:
            continue
        rows = ids // N_VIEWS == d.pano_index
        if not d.accepted:
            ok[rows] = False
        elif d.candidate_view is not None and not (repaired and d.applied):
            ok[rows & (ids % N_VIEWS == d.candidate_view)] = False
    return ok


def attachment_input(pred: BlockPrediction, view_ids: Sequence[int], rep: RepairResult, use_repair: bool,
                     cfg: RigorConfig) -> BlockPrediction:
    """The prediction an attachment uses: repaired poses when ``use_repair``, and with
    ``verify.attach_consistent_only`` the confidence of inconsistent views set to NaN (so the aligner's
    correspondence mask and confidence medians skip them)."""
    T = rep.T_block_cam if use_repair else pred.T_block_cam
    conf = pred.conf
    if cfg.verify.attach_consistent_only:
        ok = consistent_views(rep, view_ids, use_repair)
        if not ok.all():
            conf = np.where(ok[:, None, None], pred.conf, np.float32(np.nan)).astype(pred.conf.dtype)
    return BlockPrediction(pred.depth, conf, pred.K, T, pred.images, pred.info)


def attach(side: BlockPrediction, side_range: tuple[int, int], block_pred: BlockPrediction, block: Block,
           cfg: RigorConfig):
    """Fit ``S_block_J`` from the side's points (frame J) to the block's points of the same global views,
    with the sequential aligner's correspondences and estimator (one owner: rigor.method.align)."""
    side_block = Block(-1, side_range[0], side_range[1], side_range[0], side_range[1])
    try:
        src, dst, w = block_correspondences(block_pred, block, side, side_block, cfg.align)
        if len(src) < cfg.align.min_points:
            return None
        return irls_sim3(src, dst, w, cfg.align)
    except AlignmentError:
        return None


def block_target(pred: BlockPrediction, block: Block, cfg: RigorConfig) -> BlockPrediction:
    """A block's prediction as an attachment target (``verify.attach_target``; repair as the run's)."""
    rep = repair_block(pred, list(block.view_ids), cfg.repair)
    return attachment_input(pred, list(block.view_ids), rep, cfg.verify.attach_target == "repaired", cfg)


def verify_loop(job: LoopJob, joint: BlockPrediction, pred_a: BlockPrediction, pred_b: BlockPrediction,
                cfg: RigorConfig) -> LoopVerification:
    """Attach, measure and gate one candidate. ``joint`` holds window a's views then window b's; ``cfg``
    is the run config (the unit passes a view of only ``CONFIG_SECTIONS``)."""
    ids_a = list(range(*job.range_a))
    ids_b = list(range(*job.range_b))
    na = len(ids_a)
    raw, sides, accs = [], [], []
    for sl, ids in ((slice(0, na), ids_a), (slice(na, na + len(ids_b)), ids_b)):
        side = joint.views(sl)
        rep = repair_block(side, ids, cfg.repair)
        raw.append(side)
        sides.append(attachment_input(side, ids, rep, cfg.repair.repair_loop_predictions, cfg))
        accs.append(float(rep.acceptance_ratio))
    fit_a = attach(sides[0], job.range_a, block_target(pred_a, job.block_a, cfg), job.block_a, cfg)
    fit_b = attach(sides[1], job.range_b, block_target(pred_b, job.block_b, cfg), job.block_b, cfg)
    err_a = float(fit_a.mean_error_m) if fit_a is not None else float("inf")
    err_b = float(fit_b.mean_error_m) if fit_b is not None else float("inf")
    Z = fit_b.S @ fit_a.S.inverse() if fit_a is not None and fit_b is not None else None
    scale = float(Z.s) if Z is not None else float("nan")
    cross = None
    if cfg.verify.cross_side.enabled:
        limit = cfg.verify.cross_side.max_points * cfg.verify.cross_side.preselect_factor
        pa, ca = preselected_points(raw[0], sides[0].T_block_cam, limit)  # every view, as the reference
        pb, cb = preselected_points(raw[1], sides[1].T_block_cam, limit)
        cross = cross_side_check(pa, ca, pb, cb, cfg.verify.cross_side)  # its preselection is now the identity
    separation = pano_separation(job, joint, fit_a.S if fit_a is not None else None)
    ok, reasons = gate_loop(err_a, err_b, scale, accs[0], accs[1], cross, cfg.verify, separation)
    if Z is None:
        ok, reasons = False, list(reasons) + ["attachment_failed"]
    if not cfg.verify.enabled:  # legacy baseline: every candidate with a measurement is accepted
        ok = Z is not None
    return LoopVerification(job.block_a.index, job.block_b.index, bool(ok), tuple(reasons), Z, err_a, err_b,
                            scale, accs[0], accs[1], {} if cross is None else cross.to_json(), separation)
