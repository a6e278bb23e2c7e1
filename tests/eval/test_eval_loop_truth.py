"""Ground truth of loop candidates: GT distance by timestamp, true_loop, the export's columns, ablate's counts."""
import csv
import math

import numpy as np
import pytest

from rigor.cli.ablate import loop_truth_counts
from rigor.eval.config import EvalError
from rigor.eval.loop_truth import TRUE_LOOP_DISTANCE_M, accepted_truth_counts, gt_positions_at, loop_truth
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import rot_z
from rigor.io.capture import Capture, GroundTruth, Panorama
from rigor.io.tum import Trajectory, write_tum
from rigor.method.loops.retrieval import LoopCandidate
from rigor.method.loops.verify import LoopVerification
from rigor.pipeline.export.outputs import TRUTH_COLUMNS, candidate_truth, loop_rows, write_csv
from rigor.pipeline.payloads import VerifiedLoop

# GT at 30 Hz on a line, 0.9 m/s along x, from t = 100 s to 110 s; panoramas at 3 Hz, not on GT samples
GT_T = 100.0 + np.arange(301) / 30.0
GT_P = np.c_[0.9 * (GT_T - 100.0), np.full(301, 2.0), np.full(301, 1.5)]
PANO_T = 100.01 + np.arange(30) / 3.0


def test_positions_are_interpolated_at_the_panorama_times():
    pos = gt_positions_at(PANO_T, GT_T, GT_P)
    np.testing.assert_allclose(pos[:, 0], 0.9 * (PANO_T - 100.0), atol=1e-9)
    np.testing.assert_allclose(pos[:, 1:], [[2.0, 1.5]] * 30, atol=1e-12)


def test_distance_and_the_true_loop_bound():
    # 0.9 m/s * 1/3 s = 0.3 m per panorama: 4 panoramas apart = 1.2 m (true), 6 = 1.8 m (false)
    truth = loop_truth([(0, 4), (0, 6), (3, 20)], PANO_T, GT_T, GT_P)
    np.testing.assert_allclose([t.gt_distance_m for t in truth], [1.2, 1.8, 5.1], atol=1e-9)
    assert [t.true_loop for t in truth] == [True, False, False]
    # the bound is inclusive: panoramas on GT samples exactly 1.5 m apart
    gt_p = np.zeros((3, 3))
    gt_p[2, 0] = TRUE_LOOP_DISTANCE_M
    assert [t.true_loop for t in loop_truth([(0, 2)], GT_T[:3], GT_T[:3], gt_p)] == [True]
    assert loop_truth([(0, 2)], GT_T[:3], GT_T[:3], gt_p, true_distance_m=1.4)[0].true_loop is False
    assert truth[1].to_json() == {"pano_a": 0, "pano_b": 6, "gt_distance_m": pytest.approx(1.8),
                                  "true_loop": False}


def test_revisit_of_a_place_is_true_whatever_the_time_gap():
    gt_p = GT_P.copy()
    gt_p[150:, 0] = 2 * gt_p[150, 0] - gt_p[150:, 0]  # at t = 105 s turn and walk back the way it came
    pos = gt_positions_at(PANO_T, GT_T, gt_p)
    a, b = 2, int(np.argmin(np.abs(pos[16:, 0] - pos[2, 0]))) + 16
    (t,) = loop_truth([(a, b)], PANO_T, GT_T, gt_p)
    assert b - a > 10 and t.true_loop and t.gt_distance_m < 0.3


def test_panorama_outside_the_ground_truth_has_no_truth():
    times = np.r_[PANO_T, 120.0]  # 10 s after the GT ends
    (t,) = loop_truth([(0, 30)], times, GT_T, GT_P)
    assert math.isnan(t.gt_distance_m) and t.true_loop is None
    assert t.to_json()["gt_distance_m"] is None
    with pytest.raises(EvalError, match="outside"):
        loop_truth([(0, 31)], times, GT_T, GT_P)


def _capture(tmp_path, with_gt: bool) -> Capture:
    T = np.tile(np.eye(4), (len(GT_T), 1, 1))
    T[:, :3, 3] = GT_P
    write_tum(tmp_path / "gt.tum", Trajectory(GT_T, T))
    gt = GroundTruth(trajectory="gt.tum", cloud="gt.ply", depth_dir="d", mask_dir="m") if with_gt else None
    panos = tuple(Panorama(index=i, timestamp_s=float(t), file=f"{i}.png") for i, t in enumerate(PANO_T))
    return Capture(root=str(tmp_path), equirect_size=(8, 4), panoramas=panos, ground_truth=gt)


def _estimate(shift_m: float) -> np.ndarray:
    """Panorama poses of an estimate: the GT at the panorama times in another world frame (rotated 30° about
    z, moved), with panorama 20 displaced by ``shift_m`` along its own x (a loop that pulled it wrong)."""
    T = np.tile(np.eye(4), (len(PANO_T), 1, 1))
    T[:, :3, 3] = gt_positions_at(PANO_T, GT_T, GT_P)
    T[20, :3, 3] += [shift_m, 0.0, 0.0]
    W = np.eye(4)
    W[:3, :3], W[:3, 3] = rot_z(np.radians(30.0)), [5.0, -2.0, 1.0]
    return W @ T


def test_the_export_joins_the_capture_ground_truth(tmp_path):
    truth = candidate_truth(_capture(tmp_path, True), [(0, 4), (3, 20)], _estimate(0.7))
    assert truth[(0, 4)]["true_loop"] is True and truth[(3, 20)]["true_loop"] is False
    assert truth[(3, 20)]["gt_distance_m"] == pytest.approx(5.1, abs=1e-5)  # TUM text keeps ~1e-6 m
    # the relative pose error is frame-free: 0 for the untouched pair, the displacement for the other
    assert truth[(0, 4)]["gt_relative_error_m"] == pytest.approx(0.0, abs=1e-5)
    assert truth[(3, 20)]["gt_relative_error_m"] == pytest.approx(0.7, abs=1e-5)
    assert truth[(3, 20)]["gt_relative_error_deg"] == pytest.approx(0.0, abs=1e-6)
    assert candidate_truth(_capture(tmp_path, False), [(0, 4)], _estimate(0.0)) is None


def _candidate(a, b):
    return LoopCandidate(a, b, 4 * a, 4 * b + 1, 1, 0.9, (0.9,) * 4, "cyclic")


def _verification(a, b, accepted):
    ver = LoopVerification(3, 0, accepted, (), Sim3.identity(), 0.1, 0.1, 1.0, 1.0, 1.0, {"status": "ok"})
    return VerifiedLoop(ver, _candidate(a, b), (0, 20), (100, 120))


def test_export_puts_the_truth_last_and_leaves_it_empty_without_ground_truth(tmp_path):
    cands = [_candidate(0, 6), _candidate(0, 4)]  # the first is not verified: it sees fewer columns
    truth = {(t.pano_a, t.pano_b): t.to_json() for t in loop_truth([(0, 6), (0, 4)], PANO_T, GT_T, GT_P)}
    rows = loop_rows(cands, [_verification(0, 4, True)], truth=truth)
    write_csv(tmp_path / "loops.csv", rows)  # loop_rows puts the truth last
    with open(tmp_path / "loops.csv", newline="") as f:
        got = list(csv.DictReader(f))
    cols = list(got[0])
    assert cols[-len(TRUTH_COLUMNS):] == list(TRUTH_COLUMNS) and cols[-1] == "true_loop" and cols.index("accepted") < cols.index("gt_distance_m")
    assert "cross_status" in cols and cols[:3] == ["pano_a", "pano_b", "view_a"]
    assert [r["true_loop"] for r in got] == ["False", "True"]
    assert float(got[1]["gt_distance_m"]) == pytest.approx(1.2)
    assert accepted_truth_counts(got) == {"n_loops_accepted_true": 1, "n_loops_accepted_false": 0}
    plain = loop_rows(cands, [_verification(0, 4, True)])
    assert all(r["gt_distance_m"] is None and r["true_loop"] is None for r in plain)
    assert accepted_truth_counts(plain) == {"n_loops_accepted_true": None, "n_loops_accepted_false": None}


def test_ablate_counts_true_and_false_accepted_loops(tmp_path):
    rows = [{"accepted": "True", "true_loop": "True"}, {"accepted": "True", "true_loop": "False"},
            {"accepted": "True", "true_loop": "False"}, {"accepted": "False", "true_loop": "True"},
            {"accepted": "True", "true_loop": ""}]  # no GT for this one: counted neither way
    rec = tmp_path / "paper" / "reconstruction"
    rec.mkdir(parents=True)
    with open(rec / "loops.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["accepted", "true_loop"])
        w.writeheader()
        w.writerows(rows)
    assert loop_truth_counts(tmp_path / "paper") == {"n_loops_accepted_true": 1, "n_loops_accepted_false": 2}
    assert loop_truth_counts(tmp_path / "absent") == {"n_loops_accepted_true": None, "n_loops_accepted_false": None}
    assert accepted_truth_counts([]) == {"n_loops_accepted_true": 0, "n_loops_accepted_false": 0}
