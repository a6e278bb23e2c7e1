"""rigor.core.numerics: rank selection in boolean masks and 3-D unravelling equal numpy's plain forms
exactly (integer work), and the one rule for non-finite floats in JSON records."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rigor.core.numerics import finite_or_none, nth_true, unravel_3d


@pytest.mark.parametrize("shape,density", [((7,), 0.5), ((3, 5, 11), 0.05), ((4, 33, 50), 0.97)])
def test_nth_true_equals_flatnonzero(shape, density):
    rng = np.random.default_rng(0)
    mask = rng.random(shape) < density
    n = int(mask.sum())
    ranks = np.sort(rng.integers(0, n, size=min(n, 300)))
    assert np.array_equal(nth_true(mask, ranks), np.flatnonzero(mask)[ranks])
    assert np.array_equal(nth_true(mask, np.arange(n)), np.flatnonzero(mask))
    assert nth_true(mask, np.zeros(0, np.int64)).shape == (0,)


@pytest.mark.parametrize("shape", [(1, 1, 1), (3, 5, 11), (4, 33, 50)])
def test_unravel_3d_equals_numpy(shape):
    flat = np.random.default_rng(1).integers(0, np.prod(shape), size=500).astype(np.int64)
    flat[:2] = 0, np.prod(shape) - 1  # both ends of the range
    for ours, ref in zip(unravel_3d(flat, shape), np.unravel_index(flat, shape)):
        assert np.array_equal(ours, ref)


@pytest.mark.parametrize("x", [None, float("nan"), float("inf"), -float("inf"), np.float32("nan"),
                               np.float64("inf")])
def test_finite_or_none_maps_missing_and_non_finite_to_none(x):
    assert finite_or_none(x) is None


@pytest.mark.parametrize("x,expect", [(0, 0.0), (3, 3.0), (-2.5, -2.5), (np.float32(0.25), 0.25),
                                      (np.int64(7), 7.0), (np.array(1.5), 1.5), (1e308, 1e308)])
def test_finite_or_none_keeps_finite_values_as_python_floats(x, expect):
    y = finite_or_none(x)
    assert type(y) is float and y == expect


def test_finite_or_none_gives_strict_json():
    record = {k: finite_or_none(v) for k, v in {"a": 1.0, "b": math.nan, "c": np.inf, "d": None}.items()}
    assert json.loads(json.dumps(record, allow_nan=False)) == {"a": 1.0, "b": None, "c": None, "d": None}
