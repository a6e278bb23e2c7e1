"""rigor.core.descriptor_scores: panorama-pair scores of four-view descriptors (paper §3.4, eq. 2) against the
closed form, independent of the blocking, NaN for non-finite descriptors, clear errors."""
from __future__ import annotations

import numpy as np
import pytest

from rigor.core.descriptor_scores import pair_scores
from rigor.errors import RigorError


def random_desc(P, D=16, seed=0):
    x = np.random.default_rng(seed).normal(size=(P, 4, D))
    return (x / np.linalg.norm(x, axis=-1, keepdims=True)).astype(np.float32)


def test_pair_scores_closed_form():
    desc = random_desc(6, D=16, seed=4)
    cyc = pair_scores(desc, "cyclic", block_rows=16)
    single = pair_scores(desc, "single_view", block_rows=16)
    for t in range(6):
        for s in range(6):
            M = desc[t] @ desc[s].T
            closed_form = max(np.mean([M[v, (v + q) % 4] for v in range(4)]) for q in range(4))
            assert cyc[t, s] == pytest.approx(closed_form, abs=1e-6)
            assert single[t, s] == pytest.approx(M.max(), abs=1e-6)
    assert np.all(single >= cyc - 1e-6)


@pytest.mark.parametrize("mode", ["cyclic", "single_view"])
def test_blocking_does_not_change_the_scores(mode):
    desc = random_desc(23, D=8, seed=5)  # 23 panoramas: the last block is partial for every block size
    ref = pair_scores(desc, mode, block_rows=4 * 23)
    assert ref.shape == (23, 23) and ref.dtype == np.float64
    for rows in (1, 4, 12, 40):
        np.testing.assert_allclose(pair_scores(desc, mode, block_rows=rows), ref, rtol=0, atol=1e-6)


def test_a_cyclic_shift_of_the_views_keeps_the_cyclic_score():
    desc = random_desc(2, D=16, seed=6)
    desc[1] = np.roll(desc[0], 1, axis=0)  # panorama 1 = panorama 0 turned by one view
    assert pair_scores(desc, "cyclic")[0, 1] == pytest.approx(1.0, abs=1e-6)


def test_non_finite_descriptors_give_nan_scores():
    desc = random_desc(5, seed=7)
    desc[2, 3, 0] = np.nan
    for mode in ("cyclic", "single_view"):
        S = pair_scores(desc, mode, block_rows=8)
        assert np.isnan(S[2]).all() and np.isnan(S[:, 2]).all()
        assert np.isfinite(np.delete(np.delete(S, 2, 0), 2, 1)).all()


def test_bad_mode_and_shape_are_rigor_errors():
    with pytest.raises(RigorError, match="cyclic"):
        pair_scores(random_desc(3), "mean")
    with pytest.raises(RigorError, match=r"\(P, 4, D\)"):
        pair_scores(np.zeros((3, 16), np.float32), "cyclic")
