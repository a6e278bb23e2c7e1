"""One JSON round trip for the typed results that travel between stage units (house style: typed results).

``to_json(obj)`` writes a dataclass as strict JSON, recursively: nested dataclasses, lists and tuples (as
lists), dicts with string keys, ``None``, numpy scalars and arrays; a non-finite float becomes null.
``from_json(tp, data)`` reads it back by the type hints of ``tp``: tuples where the hint says tuple, null as
None where the hint allows None and otherwise, in a float field, as NaN (or the field's :func:`null_as`
value, e.g. inf for the error of a failed fit). A class with its own ``to_json`` / ``from_json`` that is not
a :class:`JsonRecord` (``Sim3``, a published layout) is written and read by those. Unknown and missing keys
are errors: a record is read as exactly the type that wrote it.
"""
from __future__ import annotations

import math
import numbers
import types
from dataclasses import MISSING, fields, is_dataclass
from functools import lru_cache
from typing import Any, Literal, TypeVar, Union, get_args, get_origin, get_type_hints

import numpy as np

from rigor.errors import RigorError

T = TypeVar("T")
NULL_AS = "json_null_as"


class RecordError(RigorError):
    """A JSON document does not fit the record type it is read as (or a value cannot be written as JSON)."""


class JsonRecord:
    """Mixin for frozen dataclasses: ``obj.to_json()`` and ``Cls.from_json(data)`` through this module."""

    def to_json(self) -> dict:
        return to_json(self)

    @classmethod
    def from_json(cls: type[T], data: dict) -> T:
        return from_json(cls, data)


def null_as(value: float) -> dict:
    """Field metadata: read a null in this float field as ``value`` (default NaN), e.g.
    ``err_m: float = field(metadata=null_as(math.inf))``."""
    return {NULL_AS: value}


def _own_codec(obj_or_type: Any, name: str) -> bool:
    cls = obj_or_type if isinstance(obj_or_type, type) else type(obj_or_type)
    return not issubclass(cls, JsonRecord) and callable(getattr(cls, name, None))


def to_json(obj: Any) -> Any:
    """Strict JSON (dict/list/str/int/float/bool/None, finite floats only) of ``obj``; see the module doc."""
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, numbers.Integral):
        return int(obj)
    if isinstance(obj, numbers.Real):
        x = float(obj)
        return x if math.isfinite(x) else None
    if _own_codec(obj, "to_json"):
        return to_json(obj.to_json())
    if is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_json(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, dict):
        bad = [k for k in obj if not isinstance(k, str)]
        if bad:
            raise RecordError(f"cannot write dict key {bad[0]!r} as JSON: use string keys")
        return {k: to_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_json(obj.tolist())
    raise RecordError(f"cannot write a {type(obj).__name__} as JSON: make it a dataclass or give it to_json")


def from_json(tp: type[T], data: Any) -> T:
    """Read ``data`` (from :func:`to_json`) as type ``tp`` (a dataclass or a type hint such as
    ``list[Sim3]``). Raises :class:`RecordError` when it does not fit."""
    return _read(tp, data, math.nan, getattr(tp, "__name__", str(tp)))


def _fail(where: str, want: Any, data: Any) -> RecordError:
    return RecordError(f"{where}: expected {getattr(want, '__name__', want)}, got {type(data).__name__} "
                       f"{str(data)[:60]!r}; the artifact was written by another rigor version: remove it from "
                       "the store (or use a fresh --store) to recompute it")


def _read(tp: Any, data: Any, null: float, where: str) -> Any:
    origin, args = get_origin(tp), get_args(tp)
    if tp is Any:
        return data
    if origin in (Union, types.UnionType):
        if data is None and type(None) in args:
            return None
        arms = [a for a in args if a is not type(None)]
        if len(arms) != 1:
            raise RecordError(f"{where}: only X | None unions can be read, not {tp}")
        return _read(arms[0], data, null, where)
    if origin is Literal:
        if data not in args:
            raise _fail(where, tp, data)
        return data
    if data is None and tp is float:
        return null
    if tp in (float, int, bool, str):
        return _scalar(tp, data, where)
    if origin in (list, tuple) or tp in (list, tuple):
        return _sequence(tp, origin or tp, args, data, null, where)
    if origin is dict or tp is dict:
        if not isinstance(data, dict):
            raise _fail(where, dict, data)
        return {k: _read(args[1], v, null, f"{where}[{k!r}]") for k, v in data.items()} if args else dict(data)
    if tp is np.ndarray:
        return np.asarray(data)
    if isinstance(tp, type) and _own_codec(tp, "from_json"):
        return tp.from_json(data)
    if isinstance(tp, type) and is_dataclass(tp):
        return _dataclass(tp, data, where)
    raise RecordError(f"{where}: cannot read type {tp} from JSON")


def _scalar(tp: type, data: Any, where: str) -> Any:
    if tp is float and isinstance(data, (int, float)) and not isinstance(data, bool):
        return float(data)
    if isinstance(data, tp) and (tp is bool or not isinstance(data, bool)):
        return data
    raise _fail(where, tp, data)


def _sequence(tp: Any, origin: type, args: tuple, data: Any, null: float, where: str) -> Any:
    if not isinstance(data, list):
        raise _fail(where, tp, data)
    if origin is list or not args or (len(args) == 2 and args[1] is Ellipsis):
        items = [_read(args[0] if args else Any, v, null, f"{where}[{i}]") for i, v in enumerate(data)]
        return items if origin is list else tuple(items)
    if len(args) != len(data):
        raise _fail(where, tp, data)
    return tuple(_read(a, v, null, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, data)))


@lru_cache(maxsize=None)
def _hints(cls: type) -> dict[str, Any]:
    return get_type_hints(cls)


def _dataclass(cls: type, data: Any, where: str) -> Any:
    if not isinstance(data, dict):
        raise _fail(where, cls, data)
    init = [f for f in fields(cls) if f.init]
    unknown = set(data) - {f.name for f in init}
    if unknown:
        raise RecordError(f"{where}: unknown keys {sorted(unknown)} for {cls.__name__}; the artifact was written "
                          "by another rigor version: remove it from the store to recompute it")
    hints, kw = _hints(cls), {}
    for f in init:
        if f.name in data:
            kw[f.name] = _read(hints[f.name], data[f.name], f.metadata.get(NULL_AS, math.nan), f"{where}.{f.name}")
        elif f.default is MISSING and f.default_factory is MISSING:
            raise RecordError(f"{where}: missing key {f.name!r} of {cls.__name__}; the artifact was written by "
                              "another rigor version: remove it from the store to recompute it")
    return cls(**kw)
