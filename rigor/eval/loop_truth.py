"""Ground truth of loop candidates (issue 15 item 5): how far apart a candidate's two panoramas really are.

A panorama's GT position is the GT trajectory at the panorama's timestamp, found as the evaluation finds
it (:func:`rigor.eval.association.associate`, here with the roles turned round: the GT is interpolated at
the panorama times). A candidate is a *true loop* when its panoramas are at most ``TRUE_LOOP_DISTANCE_M``
apart, the positive bound of the paper's retrieval metric (§4.3, :mod:`rigor.eval.retrieval_ap`).
Positions and distances are in the GT frame, metres. :func:`relative_pose_errors` is the one place that reads
a run's estimate: how far the final trajectory's relative pose of a loop's two panoramas is from the GT's (a
loop that was wrongly placed and kept shows there, whatever its GT distance).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from rigor.eval.association import associate
from rigor.eval.config import AssociationConfig, EvalError
from rigor.geometry.interpolate import interpolate_poses
from rigor.geometry.so3 import rotation_angle_deg

TRUE_LOOP_DISTANCE_M = 1.5
_TRUE = {"true", "1", "yes"}


@dataclass(frozen=True)
class LoopTruth:
    """One candidate's truth: ``gt_distance_m`` NaN and ``true_loop`` None when a panorama has no GT pose."""

    pano_a: int
    pano_b: int
    gt_distance_m: float
    true_loop: bool | None

    def to_json(self) -> dict:
        d = self.gt_distance_m
        return {"pano_a": self.pano_a, "pano_b": self.pano_b,
                "gt_distance_m": d if math.isfinite(d) else None, "true_loop": self.true_loop}


def gt_positions_at(times_s: np.ndarray, gt_times_s: np.ndarray, gt_positions: np.ndarray,
                    config: AssociationConfig | None = None) -> np.ndarray:
    """GT positions (N, 3) float64 (GT frame, m) at ``times_s`` (N,) strictly increasing seconds; NaN rows
    where the GT does not cover a time (outside its span or across a gap > ``max_gap_s``)."""
    t = np.asarray(times_s, dtype=np.float64)
    cfg = (config or AssociationConfig()).model_copy(update={"ignore_before_s": None})
    assoc = associate(gt_times_s, gt_positions, t, np.zeros((len(t), 3)), cfg)
    out = np.full((len(t), 3), np.nan)
    out[np.searchsorted(t, assoc.times_s)] = assoc.est  # matched times are a subset of t, in order
    return out


def loop_truth(pairs: Iterable[tuple[int, int]], pano_times_s: np.ndarray, gt_times_s: np.ndarray,
               gt_positions: np.ndarray, true_distance_m: float = TRUE_LOOP_DISTANCE_M,
               config: AssociationConfig | None = None) -> list[LoopTruth]:
    """Truth of each candidate ``(pano_a, pano_b)`` (panorama indices into ``pano_times_s`` (P,)), against
    a GT trajectory ``gt_times_s`` (G,), ``gt_positions`` (G, 3). Raises EvalError for an index out of range."""
    pos = gt_positions_at(pano_times_s, gt_times_s, gt_positions, config)
    out = []
    for a, b in pairs:
        a, b = int(a), int(b)
        if not (0 <= a < len(pos) and 0 <= b < len(pos)):
            raise EvalError(f"loop candidate ({a}, {b}) names a panorama outside 0..{len(pos) - 1}: "
                            "the candidates and the capture do not belong together")
        d = float(np.linalg.norm(pos[a] - pos[b]))
        out.append(LoopTruth(a, b, d, bool(d <= true_distance_m) if math.isfinite(d) else None))
    return out


def relative_pose_errors(pairs: Iterable[tuple[int, int]], est_poses: np.ndarray, pano_times_s: np.ndarray,
                         gt_times_s: np.ndarray, gt_poses: np.ndarray) -> list[tuple[float, float]]:
    """Per pair ``(a, b)``: the error of the estimate's relative pose ``T_a^-1 T_b`` (``est_poses`` (P, 4, 4),
    one per panorama, the estimate's units) against the GT's at the panorama times: ``(translation error,
    rotation error in degrees)``; NaN where the GT does not cover a panorama. Frame-free (relative poses),
    but not scale-free: with a non-metric predictor the translation error carries the estimate's scale."""
    gt, ok = interpolate_poses(gt_times_s, gt_poses, pano_times_s)
    out = []
    for a, b in pairs:
        if not (ok[a] and ok[b]):
            out.append((math.nan, math.nan))
            continue
        rel_e = np.linalg.inv(est_poses[a]) @ est_poses[b]
        rel_g = np.linalg.inv(gt[a]) @ gt[b]
        out.append((float(np.linalg.norm(rel_e[:3, 3] - rel_g[:3, 3])),
                    float(rotation_angle_deg(rel_e[:3, :3], rel_g[:3, :3]))))
    return out


def _is_true(v) -> bool:
    return v is True or str(v).strip().lower() in _TRUE


def accepted_truth_counts(rows: Sequence[dict]) -> dict[str, int | None]:
    """Accepted loops that are true / false by ground truth, from ``loops.csv`` rows (dicts, as read by
    ``csv.DictReader`` or written by the export). Both None when the rows carry no truth (no GT)."""
    accepted = [r for r in rows if _is_true(r.get("accepted"))]
    known = [r for r in accepted if r.get("true_loop") not in (None, "")]
    if rows and all(r.get("true_loop") in (None, "") for r in rows):
        return {"n_loops_accepted_true": None, "n_loops_accepted_false": None}
    n_true = sum(1 for r in known if _is_true(r["true_loop"]))
    return {"n_loops_accepted_true": n_true, "n_loops_accepted_false": len(known) - n_true}
