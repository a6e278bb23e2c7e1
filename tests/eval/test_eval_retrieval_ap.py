"""rigor.eval.retrieval_ap (paper §4.3): AP and recall at 99 % precision against their closed forms, and the
cyclic score ranking true revisits above one-view aliasing."""
import numpy as np
import pytest
from descriptor_helpers import random_desc, revisit, unit  # noqa: F401  (tests/descriptor_helpers.py)

from rigor.eval.retrieval_ap import average_precision, recall_at_precision, retrieval_ap


def test_average_precision_and_recall_closed_form():
    s = np.array([0.9, 0.8, 0.7, 0.6])
    y = np.array([True, False, True, False])
    assert average_precision(s, y) == pytest.approx((1 + 2 / 3) / 2)
    assert recall_at_precision(s, y, 0.99) == pytest.approx(0.5)
    assert average_precision(np.array([np.nan, 0.1]), np.array([False, True])) == 1.0
    assert np.isnan(average_precision(s, np.zeros(4, bool)))


def test_retrieval_ap_prefers_cyclic_under_aliasing():
    P, D = 200, 64
    rng = np.random.default_rng(5)
    desc = random_desc(P, D)
    pos = np.zeros((P, 3))
    pos[:, 0] = np.arange(P) * 5.0  # a straight walk: no revisit except the ones we plant
    for k in range(8):  # true revisits, all four views agree (noisy)
        t, s = 5 + 10 * k, 110 + 10 * k
        pos[s] = pos[t]
        revisit(desc, t, s, q=k % 4, noise=0.1, seed=k)
    for k in range(8):  # aliasing: one view is a near-copy of a view elsewhere
        t, s = 10 + 10 * k, 115 + 10 * k
        desc[s, 0] = unit(desc[t, 2] + 0.02 * rng.normal(size=D))
    cyc = retrieval_ap(desc, pos, "cyclic")
    single = retrieval_ap(desc, pos, "single_view")
    assert cyc["n_pos"] == 8 and cyc["ap"] > 0.95
    assert single["ap"] < cyc["ap"]
