"""The one JSON round trip of typed results (rigor.core.records): strict JSON out, the same record back."""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from rigor.core.records import JsonRecord, RecordError, from_json, null_as, to_json
from rigor.geometry.sim3 import Sim3
from rigor.geometry.so3 import so3_exp


@dataclass(frozen=True)
class Inner(JsonRecord):
    name: str
    value: float


@dataclass(frozen=True)
class Outer(JsonRecord):
    index: int
    S: Sim3
    maybe: Sim3 | None
    pair: tuple[int, int]
    scores: tuple[float, ...]
    inner: list[Inner]
    err_m: float = field(metadata=null_as(math.inf))
    ratio: float = math.nan
    note: str | None = None
    info: dict = field(default_factory=dict)


def strict(obj) -> dict:
    """to_json, through a strict JSON text and back (what the store keeps)."""
    return json.loads(json.dumps(to_json(obj), allow_nan=False))


def sample() -> Outer:
    S = Sim3(1.3, so3_exp([0.1, -0.2, 0.3]), np.array([1.0, -2.0, 0.5]))
    return Outer(np.int64(7), S, None, (3, 9), (0.25, np.float32(0.5)), [Inner("a", 1.5), Inner("b", math.nan)],
                 math.inf, 0.75, "x", {"k": [1, 2.5], "nan": math.nan})


def test_round_trip_restores_types_and_values():
    back = Outer.from_json(strict(sample()))
    ref = sample()
    assert type(back.index) is int and back.index == 7 and back.pair == (3, 9) and back.scores == (0.25, 0.5)
    np.testing.assert_array_equal(back.S.R, ref.S.R)
    assert back.S.s == ref.S.s and np.array_equal(back.S.t, ref.S.t) and back.maybe is None
    assert back.inner[0] == Inner("a", 1.5) and math.isnan(back.inner[1].value)
    assert back.err_m == math.inf  # null_as(inf): a failed fit's error stays infinite
    assert back.ratio == 0.75 and back.note == "x" and back.info == {"k": [1, 2.5], "nan": None}


def test_output_is_strict_json_in_field_order():
    doc = to_json(sample())
    assert list(doc) == ["index", "S", "maybe", "pair", "scores", "inner", "err_m", "ratio", "note", "info"]
    assert doc["err_m"] is None and doc["inner"][1]["value"] is None and doc["S"] == sample().S.to_json()
    assert doc["pair"] == [3, 9] and type(doc["scores"][1]) is float
    json.dumps(doc, allow_nan=False)  # raises on NaN/inf


def test_null_float_without_metadata_reads_as_nan_and_defaults_fill_in():
    d = strict(sample())
    d["ratio"] = None
    del d["note"], d["info"]
    back = Outer.from_json(d)
    assert math.isnan(back.ratio) and back.note is None and back.info == {}


@pytest.mark.parametrize("change", ["unknown", "missing", "wrong_type", "tuple_length", "bool_as_int"])
def test_a_document_that_does_not_fit_raises_record_error(change):
    d = strict(sample())
    if change == "unknown":
        d["extra"] = 1
    elif change == "missing":
        del d["index"]
    elif change == "wrong_type":
        d["index"] = "7"
    elif change == "tuple_length":
        d["pair"] = [1, 2, 3]
    else:
        d["index"] = True
    with pytest.raises(RecordError, match="store"):
        Outer.from_json(d)


def test_hint_types_read_at_top_level():
    Ss = [Sim3.identity(), Sim3(2.0, np.eye(3), np.ones(3))]
    back = from_json(list[Sim3], strict(Ss))
    assert [S.s for S in back] == [1.0, 2.0] and np.array_equal(back[1].t, np.ones(3))
    t = from_json(tuple[float, ...], [1, None])
    assert type(t) is tuple and t[0] == 1.0 and type(t[0]) is float and math.isnan(t[1])


def test_unwritable_values_raise():
    with pytest.raises(RecordError, match="string keys"):
        to_json({1: 2})
    with pytest.raises(RecordError, match="cannot write"):
        to_json(object())
