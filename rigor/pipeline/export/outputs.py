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

from rigor.eval.loop_truth import loop_truth
from rigor.method.blocks import Block, owner_of_view
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import proj_so3
from rigor.geometry.views import view_rotations
from rigor.io.capture import Capture
from rigor.io.tum import Trajectory, read_tum, write_tum

TRUTH_COLUMNS = ("gt_distance_m", "true_loop")  # loops.csv's last columns (empty without ground truth)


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
    ts = capture.timestamps()
    write_tum(out / f"trajectory{suffix}.tum", Trajectory(ts, panorama_poses(T_views)),
              header="timestamp tx ty tz qx qy qz qw  (rig centre + base orientation, T_world_pano)")
    if suffix:
        return
    write_tum(out / "views.tum", Trajectory(np.repeat(ts, 4), T_views),
              header="timestamp tx ty tz qx qy qz qw  (one row per view, names in views.csv)")
    with open(out / "views.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["row", "pano_index", "view_index", "timestamp_s", "name"])
        for g in range(len(T_views)):
            p, v = divmod(g, 4)
            w.writerow([g, p, v, repr(float(ts[p])), f"{p:06d}_v{v:02d}"])
    np.savetxt(out / "camera_poses.txt", T_views.reshape(-1, 16), fmt="%.9g")
    np.savetxt(out / "intrinsic.txt", np.stack([K_views[:, 0, 0], K_views[:, 1, 1], K_views[:, 0, 2],
                                                K_views[:, 1, 2]], 1), fmt="%.6f", header="fx fy cx cy")


def write_csv(path: Path, rows: list[dict], last: tuple[str, ...] = ()) -> None:
    """Rows of flat dicts -> CSV (columns in first-seen order, those named in ``last`` at the end; lists as
    JSON)."""
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    cols = [c for c in cols if c not in last] + [c for c in last if c in cols]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({k: json.dumps(v) if isinstance(v, (list, dict, tuple)) else v for k, v in r.items()})


def candidate_truth(capture: Capture, pairs: list[tuple[int, int]]) -> dict[tuple[int, int], dict] | None:
    """GT distance and ``true_loop`` of each candidate pair (``rigor.eval.loop_truth``), None without GT."""
    gt = capture.ground_truth
    if gt is None:
        return None
    traj = read_tum(capture.gt_path(gt.trajectory))
    truth = loop_truth(pairs, capture.timestamps(), traj.timestamps_s, traj.positions)
    return {(t.pano_a, t.pano_b): t.to_json() for t in truth}


def loop_rows(candidates: list[dict], verifications: list[dict],
              truth: dict[tuple[int, int], dict] | None = None) -> list[dict]:
    """One row per retrieval candidate, joined with its verification when it was verified, and with its
    ground truth (``TRUTH_COLUMNS``, None without ``truth``) at the end."""
    by_pair = {(v["candidate"]["pano_a"], v["candidate"]["pano_b"]): v for v in verifications}
    rows = []
    for c in candidates:
        v = by_pair.get((c["pano_a"], c["pano_b"]))
        row = {"pano_a": c["pano_a"], "pano_b": c["pano_b"], "view_a": c["view_a"], "view_b": c["view_b"],
               "shift": c["shift"], "score": c["score"], "view_scores": c.get("view_scores"),
               "verified": v is not None}
        if v is not None:
            ver = v["verification"]
            row.update({"block_a": ver["block_a"], "block_b": ver["block_b"], "range_a": v["range_a"],
                        "range_b": v["range_b"], "err_a_m": ver["err_a_m"], "err_b_m": ver["err_b_m"],
                        "scale": ver["scale"], "rig_acceptance_a": ver["rig_acceptance_a"],
                        "rig_acceptance_b": ver["rig_acceptance_b"],
                        **{f"cross_{k}": x for k, x in ver["cross_side"].items() if not isinstance(x, (list, dict))},
                        "accepted": ver["accepted"], "reasons": ";".join(ver["reasons"])})
        else:
            row.update({"accepted": False, "reasons": "not_verified (another candidate of this block pair ranked higher, or same block)"})
        t = (truth or {}).get((c["pano_a"], c["pano_b"]), {})
        row.update({k: t.get(k) for k in TRUTH_COLUMNS})
        rows.append(row)
    return rows
