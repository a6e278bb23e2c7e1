"""The Hilti-Trimble-Oxford challenge's score: the one owner of its formula.

Per ground-truth pose ``100 exp(-0.4605 e)`` with ``e`` the position error in metres (0.4605 = ln(10) / 5, so
a 5 m error scores 10), averaged over the scored poses; a submission that covers less than 99 % of the
ground-truth poses scores 0. The SLAM task scores the SE(3)-aligned estimate in 3D (no scale correction), the
localization task the estimate as given, in the plan frame, x and y only.
"""
from __future__ import annotations

import numpy as np

SCORE_DECAY_PER_M = 0.4605
MIN_COVERAGE = 0.99


def benchmark_score(errors_m: np.ndarray, coverage: float) -> float:
    """Mean of ``100 exp(-0.4605 e)`` over ``errors_m`` (M,) metres; 0.0 when ``coverage < 0.99`` or M = 0."""
    e = np.asarray(errors_m, dtype=np.float64)
    if coverage < MIN_COVERAGE or e.size == 0:
        return 0.0
    return float(np.mean(100.0 * np.exp(-SCORE_DECAY_PER_M * e)))
