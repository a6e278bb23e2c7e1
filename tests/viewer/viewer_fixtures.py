"""A small finished run directory for the viewer tests (a ring of 30 panoramas, a cloud, two loop rows)."""
from __future__ import annotations

import csv
import json
import socket
from pathlib import Path

import numpy as np

from rigor.geometry.sim3 import Sim3
from rigor.io.ply import write_ply
from rigor.io.tum import Trajectory, write_tum

N_PANOS, N_POINTS = 30, 5000


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def make_run(root: Path, evaluated: bool = False) -> Path:
    rec = root / "reconstruction"
    rec.mkdir(parents=True)
    t = np.linspace(0, 2 * np.pi, N_PANOS, endpoint=False)
    T = np.tile(np.eye(4), (N_PANOS, 1, 1))
    T[:, :3, 3] = np.stack([6 * np.cos(t), np.zeros_like(t), 4 * np.sin(t)], 1)  # y-down world
    write_tum(rec / "trajectory.tum", Trajectory(np.arange(N_PANOS) / 3.0, T))
    rng = np.random.default_rng(0)
    write_ply(rec / "reconstruction.ply", rng.normal(scale=3, size=(N_POINTS, 3)),
              rng.integers(0, 255, (N_POINTS, 3), dtype=np.uint8))
    with open(rec / "loops.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["pano_a", "pano_b", "verified", "accepted"])
        w.writerows([[0, 29, True, True], [3, 20, True, False], [4, 21, False, False]])
    if evaluated:
        S = Sim3(1.0, np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]), np.array([5.0, 5.0, 0.0]))  # y-down -> z-up
        (root / "eval").mkdir()
        (root / "eval" / "metrics.json").write_text(json.dumps(
            {"trajectory": {"S_gt_est_se3": S.to_json()}, "registration": {"S_gt_rec": S.to_json()}}))
    return root
