"""The run directory's reconstruction files (architecture.md §7), written from stage results.

Pose of global view g = owner block k's (repaired) local pose moved by ``G_k`` (rigid; the block scale goes
into the centre). Panorama row of trajectory.tum: centre = coordinate-wise median of its four view centres
(reference §10.1), orientation = chordal mean of ``R_v Q_v^T`` (the rig's base orientation).
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from rigor.core.numerics import finite_or_none
from rigor.core.records import to_json
from rigor.eval.loop_truth import loop_truth, relative_pose_errors
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import proj_so3
from rigor.geometry.views import N_VIEWS, view_rotations
from rigor.io.capture import Capture
from rigor.io.tum import Trajectory, read_tum, write_tum
from rigor.method.blocks import Block, owner_of_view
from rigor.pipeline.export.frames import write_frames_tum
from rigor.method.graph import LoopDecision
from rigor.method.loops.retrieval import LoopCandidate
from rigor.pipeline.payloads import VerifiedLoop

TRUTH_COLUMNS = ("gt_distance_m", "gt_relative_error_m", "gt_relative_error_deg", "true_loop")  # loops.csv's last columns (empty without ground truth)


def view_poses(blocks: list[Block], T_repaired: dict[int, np.ndarray], G: list[Sim3], n_views: int) -> np.ndarray:
    """World poses ``T_world_cam`` (n_views, 4, 4) of every view from its owner block."""
    out = np.empty((n_views, 4, 4))
    for g in range(n_views):
        b = owner_of_view(blocks, g)
        out[g] = G[b.index].apply_pose(T_repaired[b.index][g - b.start])
    return out


def panorama_poses(T_views: np.ndarray) -> np.ndarray:
    """(P*4, 4, 4) view poses -> (P, 4, 4) rig poses (median centre, chordal-mean base orientation)."""
    T = T_views.reshape(-1, 4, 4, 4)
    Q = view_rotations()
    out = np.tile(np.eye(4), (len(T), 1, 1))
    out[:, :3, 3] = np.median(T[:, :, :3, 3], axis=1)
    base = T[:, :, :3, :3] @ np.swapaxes(Q, -1, -2)[None]
    out[:, :3, :3] = proj_so3(base.sum(axis=1))
    return out


def write_pose_files(out: Path, capture: Capture, T_views: np.ndarray, K_views: np.ndarray, suffix: str = "") -> None:
    """trajectory{suffix}.tum and frames{suffix}.tum (every source frame, :mod:`.frames`) from ``T_views`` (4P, 4, 4) world view poses; without ``suffix`` also views.tum,
    views.csv, camera_poses.txt and intrinsic.txt (``K_views`` (4P, 3, 3), pixels at prediction size)."""
    ts = capture.timestamps()
    T_pano = panorama_poses(T_views)
    write_tum(out / f"trajectory{suffix}.tum", Trajectory(ts, T_pano),
              header="timestamp tx ty tz qx qy qz qw  (rig centre + base orientation, T_world_pano)")
    write_frames_tum(out / f"frames{suffix}.tum", capture, T_pano)
    if suffix:
        return
    body = body_poses(capture, panorama_poses(T_views))
    if body is not None:
        write_tum(out / f"trajectory_{capture.body_frame}.tum", Trajectory(ts, body),
                  header=f"timestamp tx ty tz qx qy qz qw  (T_world_{capture.body_frame} = T_world_pano R_pano_body)")
    write_tum(out / "views.tum", Trajectory(np.repeat(ts, N_VIEWS), T_views),
              header="timestamp tx ty tz qx qy qz qw  (one row per view, names in views.csv)")
    with open(out / "views.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["row", "pano_index", "view_index", "timestamp_s", "name"])
        for g in range(len(T_views)):
            p, v = divmod(g, N_VIEWS)
            w.writerow([g, p, v, repr(float(ts[p])), f"{p:06d}_v{v:02d}"])
    np.savetxt(out / "camera_poses.txt", T_views.reshape(-1, 16), fmt="%.9g")
    np.savetxt(out / "intrinsic.txt", np.stack([K_views[:, 0, 0], K_views[:, 1, 1], K_views[:, 0, 2],
                                                K_views[:, 1, 2]], 1), fmt="%.6f", header="fx fy cx cy")


def body_poses(capture: Capture, T_world_pano: np.ndarray) -> np.ndarray | None:
    """``T_world_body`` (P, 4, 4) of a capture with a body frame and every ``R_pano_body`` (a stitched bag:
    the panorama is centred on the body, cam0, so only the rotation changes); None otherwise."""
    if capture.body_frame is None or any(p.R_pano_body is None for p in capture.panoramas):
        return None
    R = np.stack([np.array(p.R_pano_body, dtype=np.float64).reshape(3, 3) for p in capture.panoramas])
    out = np.array(T_world_pano, dtype=np.float64, copy=True)
    out[:, :3, :3] = T_world_pano[:, :3, :3] @ R
    return out


def write_csv(path: Path, rows: list[dict]) -> None:
    """Rows of flat dicts -> CSV (columns in first-seen order; lists as JSON)."""
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: json.dumps(v) if isinstance(v, (list, dict, tuple)) else v for k, v in r.items()})


GRAPH_COLUMNS = ("graph_consistent", "graph_kept", "graph_chain_chi2", "graph_residual_before",
                 "graph_residual_after", "graph_reason")


def candidate_truth(capture: Capture, pairs: list[tuple[int, int]],
                    T_pano: np.ndarray) -> dict[tuple[int, int], dict] | None:
    """GT distance, the final relative pose's error against the GT (``T_pano`` (P, 4, 4) the run's panorama
    poses) and ``true_loop`` of each candidate pair (``rigor.eval.loop_truth``), None without GT."""
    gt = capture.ground_truth
    if gt is None:
        return None
    traj = read_tum(capture.gt_path(gt.trajectory))
    truth = loop_truth(pairs, capture.timestamps(), traj.timestamps_s, traj.positions)
    rel = relative_pose_errors(pairs, T_pano, capture.timestamps(), traj.timestamps_s, traj.poses)
    return {(t.pano_a, t.pano_b): {**t.to_json(), "gt_relative_error_m": finite_or_none(m),
                                   "gt_relative_error_deg": finite_or_none(d)}
            for t, (m, d) in zip(truth, rel)}


def loop_rows(candidates: list[LoopCandidate], verifications: list[VerifiedLoop],
              graph_loops: list[LoopDecision] | None = None,
              truth: dict[tuple[int, int], dict] | None = None) -> list[dict]:
    """loops.csv (a published layout): one row per retrieval candidate, joined with its verification when it
    was verified, with the pose graph's decision (matched by panorama pair) when it was accepted, and with
    its ground truth (:data:`TRUTH_COLUMNS`, None without ``truth``); non-finite errors and scales are
    empty, ranges are global view ids ``[start, stop)``. Every row has every column (None where it does not
    apply), in one order: the graph columns (:data:`GRAPH_COLUMNS`), then the truth columns, last, so
    loops.csv keeps its columns whichever row comes first."""
    by_pair = {(v.candidate.pano_a, v.candidate.pano_b): v for v in verifications}
    decided = {(d.info.get("pano_a"), d.info.get("pano_b")): d for d in graph_loops or []}
    rows = []
    for c in candidates:
        v = by_pair.get((c.pano_a, c.pano_b))
        row = {"pano_a": c.pano_a, "pano_b": c.pano_b, "view_a": c.view_a, "view_b": c.view_b,
               "shift": c.shift, "score": c.score, "view_scores": to_json(c.view_scores),
               "verified": v is not None}
        if v is not None:
            ver = v.verification
            row.update({"block_a": ver.block_a, "block_b": ver.block_b, "range_a": to_json(v.range_a),
                        "range_b": to_json(v.range_b), "err_a_m": finite_or_none(ver.err_a_m),
                        "err_b_m": finite_or_none(ver.err_b_m), "scale": finite_or_none(ver.scale),
                        "rig_acceptance_a": finite_or_none(ver.rig_acceptance_a),
                        "rig_acceptance_b": finite_or_none(ver.rig_acceptance_b),
                        "separation_m": finite_or_none(ver.separation_m),
                        **{f"cross_{k}": x for k, x in ver.cross_side.items() if not isinstance(x, (list, dict))},
                        "accepted": ver.accepted, "reasons": ";".join(ver.reasons)})
        else:
            row.update({"accepted": False, "reasons": "not_verified (another candidate of this block pair ranked higher, or same block)"})
        d = decided.get((c.pano_a, c.pano_b)) if row["accepted"] else None
        row.update(dict.fromkeys(GRAPH_COLUMNS) if d is None else
                   {"graph_consistent": d.consistent, "graph_kept": d.kept,
                    "graph_chain_chi2": finite_or_none(d.chain_chi2),
                    "graph_residual_before": finite_or_none(d.residual_before),
                    "graph_residual_after": finite_or_none(d.residual_after), "graph_reason": d.reason})
        t = (truth or {}).get((c.pano_a, c.pano_b), {})
        row.update({k: t.get(k) for k in TRUTH_COLUMNS})
        rows.append(row)
    cols: list[str] = []
    for r in sorted(rows, key=lambda r: not r["verified"]):  # a verified row's order, whichever comes first
        cols += [k for k in r if k not in cols and k not in GRAPH_COLUMNS + TRUTH_COLUMNS]
    cols += GRAPH_COLUMNS + TRUTH_COLUMNS
    return [{k: r.get(k) for k in cols} for r in rows]
