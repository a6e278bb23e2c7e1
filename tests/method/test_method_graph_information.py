"""The pose graph's information model: per-edge sigmas from alignment and attachment residuals."""
import math

import numpy as np
import pytest

from rigor.config.stages import GraphConfig
from rigor.geometry.sim3 import Sim3
from rigor.method.graph_information import AlignEvidence, EdgeSigmas, loop_sigmas, sequential_sigmas, unit_sigmas
from rigor.method.sim3_fit import AlignResult

CFG = GraphConfig()
INFO = CFG.information


def test_a_good_fit_gets_the_floors():
    s = sequential_sigmas(AlignEvidence(0.0, 65536, 4.0, True), CFG)
    assert s.rot_rad == pytest.approx(math.radians(INFO.seq_rot_deg))
    assert s.trans_m == pytest.approx(INFO.seq_trans_m) and s.log_scale == pytest.approx(INFO.seq_log_scale)
    assert s.bias_rot_rad == pytest.approx(math.radians(INFO.seq_bias_rot_deg))
    assert sequential_sigmas(None, CFG) == s  # no record: floors


def test_the_fit_term_is_the_residual_over_the_effective_points_and_the_spread():
    err, spread = 0.8, 4.0
    s = sequential_sigmas(AlignEvidence(err, 65536, spread, True), CFG)
    t_fit = err / math.sqrt(INFO.effective_points_max)  # 65536 points count as effective_points_max
    assert s.trans_m == pytest.approx(math.hypot(INFO.seq_trans_m, t_fit))
    assert s.rot_rad == pytest.approx(math.hypot(math.radians(INFO.seq_rot_deg), t_fit / spread))
    assert s.log_scale == pytest.approx(math.hypot(INFO.seq_log_scale, t_fit / spread))
    few = sequential_sigmas(AlignEvidence(err, 16, spread, True), CFG)
    assert few.trans_m == pytest.approx(math.hypot(INFO.seq_trans_m, err / 4))  # sqrt(16) points
    worse = sequential_sigmas(AlignEvidence(2 * err, 65536, spread, True), CFG)
    assert worse.trans_m > s.trans_m and worse.rot_rad > s.rot_rad


def test_unknown_spread_uses_the_nominal_one():
    old = AlignEvidence.from_result(AlignResult(Sim3.identity(), 0.5, 1000, 3, "points", True, ""))  # no spread
    assert math.isnan(old.spread_m)
    nominal = AlignEvidence(0.5, 1000, INFO.nominal_spread_m, True)
    assert sequential_sigmas(old, CFG) == sequential_sigmas(nominal, CFG)


def test_a_bridged_edge_gets_large_sigmas():
    rec = AlignEvidence.from_result(AlignResult(Sim3.identity(), math.nan, 0, 0, "poses", False, "no overlap"))
    s, good = sequential_sigmas(rec, CFG), sequential_sigmas(None, CFG)
    np.testing.assert_allclose(s.total(), INFO.bridged_factor * good.total())


def test_loop_sigmas_add_both_attachments():
    a, b = 0.2, 0.3
    s = loop_sigmas(a, b, CFG)
    t_fit = math.sqrt((a * a + b * b) / INFO.effective_points_max)
    assert s.trans_m == pytest.approx(math.hypot(INFO.loop_trans_m, t_fit))
    assert s.rot_rad == pytest.approx(math.hypot(math.radians(INFO.loop_rot_deg), t_fit / INFO.nominal_spread_m))
    assert s.systematic().sum() == 0
    floors = loop_sigmas(math.nan, math.inf, CFG)
    assert floors.trans_m == pytest.approx(INFO.loop_trans_m)
    np.testing.assert_allclose(loop_sigmas(a, b, CFG, weight=4.0).total(), s.total() / 2)


def test_unit_weights_are_the_reference():
    cfg = GraphConfig(weights="unit", sequential_sigma=1.0, loop_sigma=2.0)
    assert sequential_sigmas(AlignEvidence(0.9, 10, 1.0, False), cfg) == unit_sigmas(1.0)
    np.testing.assert_allclose(loop_sigmas(0.1, 0.1, cfg, weight=4.0).total(), np.ones(7))
    np.testing.assert_allclose(unit_sigmas(1.0).total(), np.ones(7))


def test_sigma_vectors_are_in_gtsam_order():
    s = EdgeSigmas(0.1, 0.2, 0.3, 0.01, 0.02, 0.03)
    np.testing.assert_allclose(s.independent(), [0.1] * 3 + [0.2] * 3 + [0.3])
    np.testing.assert_allclose(s.total()[[0, 3, 6]], np.hypot([0.1, 0.2, 0.3], [0.01, 0.02, 0.03]))
    assert s.to_json()["rot_deg"] == pytest.approx(math.degrees(0.1))
