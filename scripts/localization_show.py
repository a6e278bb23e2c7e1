"""The localization Show table (README, "Trajectory in the floor-plan frame"): x-y error in the plan frame of
a run's localization against a synthetic capture's ground truth (already in the plan frame), and the
challenge's score (rigor.eval.benchmark), for (a) the initial pose only, (b) + registration, (c) + plan
factors — whichever the given localization folders hold.

    python scripts/localization_show.py CAPTURE LOC_DIR [LOC_DIR ...] [--init]

``LOC_DIR`` is a ``RUN/localization`` folder (or a copy of one); ``--init`` also scores its initial alignment
(``T_map_world_init`` applied to ``trajectory_est.tum`` beside it, else to ``../reconstruction/trajectory.tum``).
GT poses before 10005 s are not scored (the challenge's first 5 s); rows are matched by timestamp (1 ms).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from rigor.eval.benchmark import benchmark_score
from rigor.io.readers import open_capture
from rigor.io.tum import read_tum

IGNORE_BEFORE_S = 10005.0


def xy_errors(gt_t, gt_xy, t, xy):
    """Per scored GT row: the x-y error of the row at the same time (NaN = missing); coverage."""
    keep = gt_t >= IGNORE_BEFORE_S
    idx = np.searchsorted(t, gt_t[keep]).clip(0, len(t) - 1)
    hit = np.abs(t[idx] - gt_t[keep]) < 1e-3
    err = np.linalg.norm(xy[idx] - gt_xy[keep], axis=1)
    return err[hit], float(hit.mean())


def row(name, gt, t, xy):
    e, cov = xy_errors(gt.timestamps_s, gt.positions[:, :2], t, xy)
    return f"| {name} | {np.sqrt(np.mean(e ** 2)):.3f} | {np.max(e):.3f} | {benchmark_score(e, cov):.1f} | {cov:.3f} |"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("capture", type=Path)
    ap.add_argument("loc_dirs", type=Path, nargs="+")
    ap.add_argument("--init", action="store_true", help="also score the first folder's initial alignment")
    a = ap.parse_args()
    cap = open_capture(a.capture)
    gt = read_tum(Path(cap.root) / cap.ground_truth.trajectory)
    print("| localization | x-y RMSE (m) | x-y max (m) | score | coverage |\n|---|---|---|---|---|")
    if a.init:
        d = a.loc_dirs[0]
        est = d / "trajectory_est.tum"
        est = read_tum(est if est.exists() else d.parent / "reconstruction" / "trajectory.tum")
        T = np.asarray(json.loads((d / "localization.json").read_text())["T_map_world_init"])
        xy = (est.positions @ T[:3, :3].T + T[:3, 3])[:, :2]
        print(row("(a) initial pose only", gt, est.timestamps_s, xy))
    for d in a.loc_dirs:
        doc = json.loads((d / "localization.json").read_text())
        tr = read_tum(d / "trajectory_map.tum")
        name = "(c) + plan factors" if doc.get("refined") else "(b) + registration"
        print(row(f"{name} ({d.name})", gt, tr.timestamps_s, tr.positions[:, :2]))


if __name__ == "__main__":
    main()
