"""The loop verification gate: thresholds, reason order, fail-closed cross-side data."""
import numpy as np

from rigor.config.stages import CrossSideConfig, VerifyConfig
from rigor.method.loops.cross_side import cross_side_check
from rigor.method.loops.gate import gate_loop

NO_CROSS = VerifyConfig(cross_side=CrossSideConfig(enabled=False), max_separation_m=None)  # the reference gate
NEAR_M = 0.4  # a revisit: the two panoramas 0.4 m apart in the joint prediction


def test_reference_real_candidate_accepted():
    assert gate_loop(0.030, 0.049, 1.045, 1.0, 1.0, None, NO_CROSS) == (True, [])


def test_reference_false_candidate_rejected_in_order():
    ok, reasons = gate_loop(0.03, 2.07, 1.29, 1.0, 0.0, None, NO_CROSS)
    assert not ok and reasons == ["alignment_error_b", "scale", "rig_acceptance_b"]


def test_bounds_are_inclusive_and_non_finite_fails():
    cfg = NO_CROSS
    assert gate_loop(0.25, 0.25, 0.8, 0.8, 0.8, None, cfg)[0]
    assert gate_loop(0.1, 0.1, 1.25, 1.0, 1.0, None, cfg)[0]
    assert gate_loop(np.nan, 0.1, 1.0, 1.0, 1.0, None, cfg)[1] == ["alignment_error_a"]
    assert gate_loop(0.1, 0.1, np.inf, np.nan, 1.0, None, cfg)[1] == ["scale", "rig_acceptance_a"]
    assert gate_loop(0.26, 0.1, 0.79, 1.0, 1.0, None, cfg)[1] == ["alignment_error_a", "scale"]


def test_cross_side_enabled_fails_closed():
    cfg = VerifyConfig()
    assert gate_loop(0.03, 0.05, 1.0, 1.0, 1.0, None, cfg, NEAR_M) == (False, ["cross_side_data"])
    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 3, (5000, 3))
    conf = np.ones(5000)
    nan_side = cross_side_check(pts, conf, np.full_like(pts, np.nan), conf, cfg.cross_side)
    assert gate_loop(0.03, 0.05, 1.0, 1.0, 1.0, nan_side, cfg, NEAR_M) == (False, ["cross_side_data"])
    good = cross_side_check(pts, conf, pts + 0.002, conf, cfg.cross_side)
    assert gate_loop(0.03, 0.05, 1.0, 1.0, 1.0, good, cfg, NEAR_M) == (True, [])
    far = cross_side_check(pts, conf, pts + 8.0, conf, cfg.cross_side)
    ok, reasons = gate_loop(0.03, 2.0, 1.0, 1.0, 1.0, far, cfg, NEAR_M)
    assert not ok and reasons[0] == "alignment_error_b" and all(r.startswith("cross_side_") for r in reasons[1:])
    assert len(reasons) > 2


def test_disabled_verification_accepts_everything():
    assert gate_loop(9.0, 9.0, 3.0, 0.0, 0.0, None, VerifyConfig(enabled=False)) == (True, [])


def test_planes_only_sides_fail_on_structure_and_pass_with_every_point():
    """Floor and ceiling only (what agrees under any horizontal misplacement): no structure to compare."""
    rng = np.random.default_rng(2)
    xy = rng.uniform(-5, 5, (6000, 2))
    pts = np.r_[np.c_[xy[:3000], np.zeros(3000)], np.c_[xy[3000:], np.full(3000, 3.0)]]
    conf = np.ones(len(pts))
    cfg = VerifyConfig()
    cross = cross_side_check(pts, conf, pts + 0.002, conf, cfg.cross_side)
    assert gate_loop(0.03, 0.05, 1.0, 1.0, 1.0, cross, cfg, NEAR_M) == (False, ["cross_side_structure"])
    ref = VerifyConfig(cross_side=CrossSideConfig(structure_check=False))
    every = cross_side_check(pts, conf, pts + 0.002, conf, ref.cross_side)
    assert gate_loop(0.03, 0.05, 1.0, 1.0, 1.0, every, ref, NEAR_M) == (True, [])


def test_separation_bound_rejects_far_apart_panoramas_and_fails_closed():
    cfg = VerifyConfig(cross_side=CrossSideConfig(enabled=False))
    assert cfg.max_separation_m == 1.5
    assert gate_loop(0.03, 0.05, 1.0, 1.0, 1.0, None, cfg, 1.5) == (True, [])
    assert gate_loop(0.03, 0.05, 1.0, 1.0, 1.0, None, cfg, 1.51) == (False, ["separation"])
    assert gate_loop(0.03, 0.05, 1.0, 1.0, 1.0, None, cfg) == (False, ["separation"])  # not measured: fail closed
    ok, reasons = gate_loop(0.03, 0.05, 1.5, 1.0, 1.0, None, cfg, 7.0)
    assert not ok and reasons == ["scale", "separation"]
