import numpy as np

from rigor.eval.association import associate
from rigor.eval.config import AssociationConfig


def test_self_association_is_exact_and_full(walk):
    a = associate(walk.timestamps_s, walk.positions, walk.timestamps_s, walk.positions)
    assert a.coverage == 1.0 and a.n_matched == len(walk)
    np.testing.assert_array_equal(a.est, walk.positions)


def test_interpolation_across_allowed_gap_and_not_across_larger():
    te = np.array([0.0, 0.5, 1.25, 3.0])          # gaps 0.5, 0.75 (allowed), 1.75 (not)
    pe = np.array([[0, 0, 0], [1, 0, 0], [2.5, 0, 0], [6, 0, 0]], float)
    tg = np.array([0.25, 1.0, 1.25, 2.0, 3.5])
    pg = np.zeros((5, 3))
    a = associate(te, pe, tg, pg)
    np.testing.assert_allclose(a.times_s, [0.25, 1.0, 1.25])
    np.testing.assert_allclose(a.est[:, 0], [0.5, 1.0 + 1.5 * (0.5 / 0.75), 2.5])
    assert a.n_eligible == 5 and abs(a.coverage - 0.6) < 1e-12


def test_gap_just_above_limit_is_not_matched():
    te = np.array([0.0, 0.7500001])
    a = associate(te, np.zeros((2, 3)), np.array([0.3]), np.zeros((1, 3)))
    assert a.n_matched == 0 and a.coverage == 0.0


def test_shortened_estimate_gives_low_coverage(walk):
    keep = slice(0, int(0.9 * len(walk)))
    a = associate(walk.timestamps_s[keep], walk.positions[keep], walk.timestamps_s, walk.positions)
    assert a.coverage < 0.99
    assert abs(a.coverage - 0.9) < 0.01


def test_ignore_before_and_higher_gt_rate(walk):
    tg = np.arange(walk.timestamps_s[0], walk.timestamps_s[-1], 1 / 30)
    pg = np.zeros((len(tg), 3))
    cfg = AssociationConfig(ignore_before_s=walk.timestamps_s[0] + 5.0)
    a = associate(walk.timestamps_s, walk.positions, tg, pg, cfg)
    assert a.n_eligible == int(np.sum(tg >= cfg.ignore_before_s)) and a.coverage == 1.0
    assert a.times_s.min() >= cfg.ignore_before_s


def test_inputs_not_modified(walk):
    t0, p0 = walk.timestamps_s.copy(), walk.positions.copy()
    associate(walk.timestamps_s, walk.positions, walk.timestamps_s + 0.1, walk.positions)
    np.testing.assert_array_equal(walk.timestamps_s, t0)
    np.testing.assert_array_equal(walk.positions, p0)
