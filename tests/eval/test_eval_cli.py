import csv
import json

import cv2
import numpy as np
import pytest
from eval_fixtures import make_room

from rigor.cli import main
from rigor.eval.evaluate import evaluate_run
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import so3_exp
from rigor.io.ply import write_ply
from rigor.io.tum import Trajectory, write_tum

KEYS = ["ate_rmse_m", "ate_sim3_rmse_m", "scale", "rpe10_rmse_m", "coverage", "cd_m", "precision_25",
        "recall_25", "fscore_25", "n_panoramas", "n_loops_candidates", "n_loops_accepted", "n_repairs_applied"]
S_REC_GT = Sim3(0.8, so3_exp(np.array([0.0, 0.0, 0.6])), np.array([3.0, -1.0, 0.5]))   # non-metric run


def _csv(path, rows):
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


@pytest.fixture
def setup(tmp_path, walk):
    """GT (walk, room cloud, floor plan) and a run whose outputs are the GT in another similarity frame."""
    room = make_room(0.2)
    gt = tmp_path / "gt"
    gt.mkdir()
    write_tum(gt / "trajectory.tum", walk)
    write_ply(gt / "cloud.ply", room)
    plan = np.full((90, 140), 255, np.uint8)             # 0.1 m/px; room walls at x = 2, 12 and y = 1, 7
    cv2.rectangle(plan, (20, 89 - 70), (120, 89 - 10), 0, 1)
    cv2.imwrite(str(gt / "plan.png"), plan)
    rec = tmp_path / "run" / "reconstruction"
    rec.mkdir(parents=True)
    write_tum(rec / "trajectory.tum", Trajectory(walk.timestamps_s, S_REC_GT.apply_pose(walk.poses)))
    write_ply(rec / "reconstruction.ply", S_REC_GT.apply(room))
    _csv(rec / "loops.csv", [{"pano_a": 1, "pano_b": 90, "accepted": "True"},
                             {"pano_a": 2, "pano_b": 95, "accepted": "False"},
                             {"pano_a": 3, "pano_b": 99, "accepted": "true"}])
    _csv(rec / "rig_repair.csv", [{"pano": i, "applied": str(i % 4 == 0)} for i in range(10)])
    return tmp_path / "run", gt, walk


def test_cli_writes_metrics(setup, capsys):
    run, gt, walk = setup
    rc = main(["eval", str(run), "--gt-trajectory", str(gt / "trajectory.tum"), "--gt-cloud", str(gt / "cloud.ply"),
               "--floorplan", str(gt / "plan.png"), "--floorplan-resolution-m", "0.1"])
    assert rc == 0
    m = json.loads((run / "eval" / "metrics.json").read_text())
    assert all(k in m for k in KEYS)
    assert m["coverage"] == 1.0 and m["ate_sim3_rmse_m"] < 1e-6 and abs(m["scale"] - 1.25) < 1e-9
    assert m["ate_rmse_m"] > 0.1                          # the SE(3) fit cannot undo the scale
    assert m["cd_m"] < 1e-5 and m["fscore_25"] == 1.0 and m["precision_05"] == 1.0
    assert (m["n_panoramas"], m["n_loops_candidates"], m["n_loops_accepted"], m["n_repairs_applied"]) == \
        (len(walk), 3, 2, 3)
    assert m["registration"]["selected"] == "trajectory" and m["roi"]["floorplan"] is True
    assert abs(m["roi"]["floor_z_m"]) < 0.01 and abs(m["roi"]["ceiling_z_m"] - 3.0) < 0.01
    assert "fscore_25" in capsys.readouterr().out


def test_trajectory_only_without_csvs(setup):
    run, gt, walk = setup
    (run / "reconstruction" / "loops.csv").unlink()
    m = evaluate_run(run, gt / "trajectory.tum").to_json()
    assert m["cd_m"] is None and m["n_loops_candidates"] is None and m["n_repairs_applied"] == 3


def test_malformed_tum_is_one_line_error(setup, capsys):
    run, gt, _ = setup
    bad = gt / "bad.tum"
    bad.write_text("# t x y z qx qy qz qw\n1.0 2.0 3.0\n")
    rc = main(["eval", str(run), "--gt-trajectory", str(bad)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "bad.tum" in err and "8 columns" in err and len(err.splitlines()) == 1
    assert not (run / "eval" / "metrics.json").exists()


def test_missing_files_are_errors(setup, capsys):
    run, gt, _ = setup
    assert main(["eval", str(run), "--gt-trajectory", str(gt / "nope.tum")]) == 2
    assert "nope.tum" in capsys.readouterr().err
    (run / "reconstruction" / "reconstruction.ply").unlink()
    assert main(["eval", str(run), "--gt-trajectory", str(gt / "trajectory.tum"),
                 "--gt-cloud", str(gt / "cloud.ply")]) == 2
    assert "reconstruction.ply" in capsys.readouterr().err


def test_low_coverage_refuses_geometry_and_keeps_old_metrics(setup, capsys):
    run, gt, walk = setup
    assert main(["eval", str(run), "--gt-trajectory", str(gt / "trajectory.tum")]) == 0
    before = (run / "eval" / "metrics.json").read_bytes()
    n = int(0.9 * len(walk))
    write_tum(run / "reconstruction" / "trajectory.tum",
              Trajectory(walk.timestamps_s[:n], S_REC_GT.apply_pose(walk.poses[:n])))
    rc = main(["eval", str(run), "--gt-trajectory", str(gt / "trajectory.tum"), "--gt-cloud", str(gt / "cloud.ply")])
    assert rc == 2 and "coverage" in capsys.readouterr().err
    assert (run / "eval" / "metrics.json").read_bytes() == before


def test_benchmark_scores_and_errors_csv(setup):
    """frames.tum is scored when present (strict 10 ms coverage); --localization scores localization/
    without alignment; eval/errors.csv holds one row per GT pose."""
    run, gt, walk = setup
    assert main(["eval", str(run), "--gt-trajectory", str(gt / "trajectory.tum")]) == 0
    m = json.loads((run / "eval" / "metrics.json").read_text())
    assert m["benchmark_slam"]["source"] == "reconstruction/trajectory.tum" and m["coverage_strict"] == 1.0
    assert 0 < m["score_slam"] < 100                                 # the 1.25 scale is not corrected
    rigid = Sim3(1.0, S_REC_GT.R, S_REC_GT.t)
    write_tum(run / "reconstruction" / "frames.tum", Trajectory(walk.timestamps_s, rigid.apply_pose(walk.poses)))
    loc = run / "localization"
    loc.mkdir()
    shifted = walk.poses.copy()
    shifted[:, :3, 3] += [0.3, 0.4, 2.0]                             # 0.5 m in x-y, 2 m in z (not scored)
    write_tum(loc / "trajectory_map.tum", Trajectory(walk.timestamps_s, shifted))
    assert main(["eval", str(run), "--gt-trajectory", str(gt / "trajectory.tum"), "--localization"]) == 0
    m = json.loads((run / "eval" / "metrics.json").read_text())
    assert m["benchmark_slam"]["source"] == "reconstruction/frames.tum" and m["score_slam"] == pytest.approx(100.0)
    assert m["benchmark_localization"]["source"] == "localization/trajectory_map.tum"
    assert m["score_localization"] == pytest.approx(100.0 * np.exp(-0.4605 * 0.5), rel=1e-4)
    with open(run / "eval" / "errors.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == len(walk) and float(rows[7]["localization_error_m"]) == pytest.approx(0.5)
    assert float(rows[7]["slam_error_m"]) < 1e-6


def test_localization_without_files_is_one_line(setup, capsys):
    run, gt, _ = setup
    assert main(["eval", str(run), "--gt-trajectory", str(gt / "trajectory.tum"), "--localization"]) == 2
    assert "rigor localize" in capsys.readouterr().err
