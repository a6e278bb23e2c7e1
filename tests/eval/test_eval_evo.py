"""Cross-check of our ATE against evo (`evo_ape tum GT EST -a`), run as an external tool (evo is GPL)."""
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from rigor.eval.association import associate
from rigor.eval.trajectory import trajectory_metrics
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import so3_exp
from rigor.io.tum import Trajectory, read_tum, write_tum


def test_ate_matches_evo_ape(walk, tmp_path):
    evo_ape = Path(sys.executable).parent / "evo_ape"
    if not evo_ape.exists():
        pytest.fail(f"{evo_ape} not found: evo is part of the environment, run `make env`")
    rng = np.random.default_rng(11)
    S = Sim3(1.0, so3_exp(np.array([0.2, -0.1, 0.9])), np.array([12.0, -4.0, 1.5]))
    poses = S.apply_pose(walk.poses)
    poses[:, :3, 3] += rng.normal(0, 0.08, (len(walk), 3))
    write_tum(tmp_path / "gt.tum", walk)
    write_tum(tmp_path / "est.tum", Trajectory(walk.timestamps_s, poses))
    gt, est = read_tum(tmp_path / "gt.tum"), read_tum(tmp_path / "est.tum")
    ours = trajectory_metrics(associate(est.timestamps_s, est.positions, gt.timestamps_s, gt.positions))
    env = dict(os.environ, MPLBACKEND="Agg", HOME=str(tmp_path))
    cmd = [str(evo_ape), "tum", str(tmp_path / "gt.tum"), str(tmp_path / "est.tum"), "-a",
           "--save_results", str(tmp_path / "ape.zip")]
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    with zipfile.ZipFile(tmp_path / "ape.zip") as z:    # full precision (stdout has 6 decimals)
        rmse = float(json.loads(z.read("stats.json"))["rmse"])
    assert ours.coverage == 1.0
    assert abs(ours.ate_rmse_m - rmse) <= 1e-6 * rmse, (ours.ate_rmse_m, rmse)
