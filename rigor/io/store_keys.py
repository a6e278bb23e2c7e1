"""Cache keys, checksums and the checks of what may be stored, for the artifact store (pure functions, no IO).

A unit's key is the sha256 of canonical JSON over its stage, code version, config section, backend identity
and input keys (docs/architecture.md §6): never a run id, a path or a clock.
"""
from __future__ import annotations

import hashlib
import json
import math
from typing import Any

import numpy as np
from pydantic import BaseModel

from rigor.errors import ArtifactError
from rigor.io.store_layout import NAME

ROW_CHUNK_BYTES = 256 * 1024  # a leading-axis item at least this big is its own chunk
TARGET_CHUNK_BYTES = 4 * 1024 * 1024


def canonical_json(obj: Any) -> str:
    """Deterministic JSON (sorted keys, no spaces, no NaN); numpy scalars, paths, pydantic models allowed."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False, default=_to_json)


def _to_json(obj: Any) -> Any:
    if isinstance(obj, BaseModel):
        return obj.model_dump(mode="json")
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    if hasattr(obj, "__fspath__"):
        return str(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def make_key(stage: str, version: str, config: dict | BaseModel, backend: dict | None,
             inputs: list[str]) -> str:
    """Cache key of a stage unit: sha256 of canonical JSON of everything that changes its output.

    Args:
        stage: unit name without run-specific parts, e.g. ``"predict"`` or ``"predict/block-0003"``.
        version: the stage's code version string (bump it when the algorithm changes).
        config: the stage's own config section (dict or pydantic model).
        backend: backend identity (kind, weights sha256, ...) or None.
        inputs: content keys of the input artifacts, in their meaningful order.
    Returns:
        64 hex characters. Never depends on a run id, a path or a clock.
    """
    doc = {"stage": stage, "version": version, "config": config, "backend": backend, "inputs": list(inputs)}
    try:
        return hashlib.sha256(canonical_json(doc).encode()).hexdigest()
    except (TypeError, ValueError) as exc:
        raise ArtifactError(f"cannot build a cache key for {stage!r}: {exc}") from exc


def array_digest(arr: np.ndarray) -> str:
    """sha256 of an array's bytes, dtype and shape (C order)."""
    a = np.ascontiguousarray(arr)
    h = hashlib.sha256(a.data if a.size else b"")
    h.update(f"|{a.dtype.str}|{tuple(a.shape)}".encode())
    return h.hexdigest()


def chunks_for(shape: tuple[int, ...], itemsize: int) -> tuple[int, ...]:
    """Chunk shape: one leading index per chunk when an item is big (a view, a depth map), else ~4 MiB."""
    if not shape:
        return ()
    row_bytes = itemsize * math.prod(shape[1:])
    rows = 1 if row_bytes >= ROW_CHUNK_BYTES else min(shape[0], TARGET_CHUNK_BYTES // max(row_bytes, 1))
    return tuple(max(1, d) for d in (rows, *shape[1:]))


def check_arrays(kind: str, arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``arrays`` as numpy arrays; raises :class:`ArtifactError` for a bad name or a non-numeric dtype."""
    out = {}
    for name, a in arrays.items():
        if not NAME.match(name):
            raise ArtifactError(f"{kind}: array name {name!r} must match [A-Za-z0-9_.-]+")
        a = np.asarray(a)
        if a.dtype.kind not in "biufc":
            raise ArtifactError(f"{kind}: array {name!r} has dtype {a.dtype}; only numeric/bool arrays "
                                "are stored (no objects, no pickles): put strings into attrs")
        out[name] = a
    return out


def check_json(kind: str, obj: Any) -> None:
    """Raises :class:`ArtifactError` unless ``obj`` is plain JSON without NaN (:func:`canonical_json`)."""
    try:
        canonical_json(obj)
    except (TypeError, ValueError) as exc:
        raise ArtifactError(f"{kind}: attrs/summary must be plain JSON without NaN ({exc})") from exc
