import math

import numpy as np

from rigor.eval.benchmark import benchmark_score


def test_score_by_hand():
    # 0 m scores 100, 5 m scores 10 (exp(-0.4605 * 5) = 0.1000...), 1 m scores 63.09...
    expected = (100.0 + 100.0 * math.exp(-2.3025) + 100.0 * math.exp(-0.4605)) / 3.0
    assert math.isclose(benchmark_score(np.array([0.0, 5.0, 1.0]), coverage=1.0), expected, rel_tol=1e-12)
    assert math.isclose(100.0 * math.exp(-0.4605 * 5.0), 10.0, rel_tol=1e-3)


def test_below_99_percent_coverage_scores_zero():
    assert benchmark_score(np.zeros(10), coverage=0.989) == 0.0
    assert benchmark_score(np.zeros(10), coverage=0.99) == 100.0
    assert benchmark_score(np.zeros(0), coverage=1.0) == 0.0
