"""Content-keyed artifact store: every stage unit's output is a zarr v3 group named by its cache key.

Layout below the store root (a local directory or any fsspec URL)::

    <kind>/<key[:2]>/<key>.zarr/            one group; arrays chunked along the leading axis, Zstd
    <kind>/<key[:2]>/<key>.zarr/.complete   JSON marker written LAST: kind, key, checksums, summary
    <kind>/<key[:2]>/<key>.json             small JSON artifacts (one object, checksum inside)
    .locks/<key>.lock                       per-unit locks (rigor.io.store_lock, store_lease)
    .quarantine/                            corrupted artifacts moved aside (local stores)

An artifact without its marker does not exist. On a local directory the group is written under a temporary
name and renamed into place; on object stores it is written in place and the marker goes last. Every array
carries a sha256 of (bytes, dtype, shape); a read that fails to decode or verify quarantines the artifact
and raises :class:`ArtifactError`, so the caller recomputes it (``compute_or_reuse`` does this by itself).
No pickles: arrays are zarr, everything else is JSON.
"""
from __future__ import annotations

import hashlib
import json
import logging
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from rigor.errors import ArtifactError
from rigor.io.store_fs import StoreFS
from rigor.io.store_keys import array_digest, canonical_json, check_arrays, check_json, chunks_for, make_key
from rigor.io.store_layout import MARKER, artifact_relpath, complete_keys
from rigor.io.store_lease import cas_lease, settle_lease
from rigor.io.store_lock import local_lock

log = logging.getLogger(__name__)

FORMAT = "rigor.artifact/1"
Arrays = dict[str, np.ndarray]
__all__ = ["ArtifactRef", "ArtifactStore", "array_digest", "canonical_json", "chunks_for", "make_key"]


class ArtifactRef(BaseModel):
    """A small, JSON-serialisable handle to one complete artifact (what Prefect tasks return)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    kind: str = Field(description="artifact kind, usually the stage name (e.g. 'predict')")
    key: str = Field(description="content key (sha256 hex) from make_key")
    url: str = Field(description="where the artifact lives (path or URL), for humans and logs")
    format: Literal["zarr", "json"] = Field(default="zarr", description="zarr group or JSON file")
    summary: dict[str, Any] = Field(default_factory=dict, description="shapes/dtypes/counts, small")


class ArtifactStore:
    """Write, find, verify and lock content-keyed artifacts below ``url`` (see module docstring)."""

    def __init__(self, url: str, storage_options: dict[str, Any] | None = None) -> None:
        self.fs = StoreFS(url, storage_options)
        self.url = self.fs.url(self.fs.root)

    def __repr__(self) -> str:
        return f"ArtifactStore({self.url!r})"

    # --- paths ----------------------------------------------------------------------------------------
    def _path(self, kind: str, key: str, fmt: str) -> str:
        return self.fs.join(artifact_relpath(kind, key, fmt))

    # --- lookup ---------------------------------------------------------------------------------------
    def get(self, kind: str, key: str) -> ArtifactRef | None:
        """The complete artifact ``kind/key`` (zarr or JSON), or None. Checks the marker only."""
        zpath = self._path(kind, key, "zarr")
        try:
            marker = self.fs.read_json(f"{zpath}/{MARKER}")
            return ArtifactRef(kind=kind, key=key, url=self.fs.url(zpath), format="zarr",
                               summary=marker.get("summary", {}))
        except (FileNotFoundError, NotADirectoryError):
            pass
        except (ValueError, OSError):
            self.fs.quarantine(zpath, "unreadable completion marker")
            return None
        jpath = self._path(kind, key, "json")
        try:
            doc = self.fs.read_json(jpath)
        except (FileNotFoundError, NotADirectoryError):
            return None
        except (ValueError, OSError):
            self.fs.quarantine(jpath, "unreadable JSON artifact")
            return None
        return ArtifactRef(kind=kind, key=key, url=self.fs.url(jpath), format="json",
                           summary=doc.get("summary", {}))

    def exists(self, kind: str, key: str) -> bool:
        """True when ``kind/key`` is complete (marker present); does not verify checksums."""
        return self.get(kind, key) is not None

    def complete_keys(self, kind: str, keys: Iterable[str]) -> set[str]:
        """Those of ``keys`` whose ``kind`` artifact is complete (its marker or JSON file is there, as
        :meth:`exists` asks, but the marker is not read): one listing per ``<kind>/<key[:2]>`` folder, then a
        marker check only for the zarr groups that are there (:func:`rigor.io.store_layout.complete_keys`).
        For the thousands of pending keys that ``rigor status`` asks about during a long run, an object store
        answers a few hundred listings instead of two failed reads per missing key (on a local folder the two
        cost about the same)."""
        return complete_keys(self.fs.root, kind, keys, self.fs.listdir, self.fs.exists)

    def is_valid(self, kind: str, key: str, *, full: bool = True) -> bool:
        """True when the artifact exists and (``full``) every checksum verifies; a bad one is quarantined."""
        ref = self.get(kind, key)
        if ref is None or not full:
            return ref is not None
        try:
            self.read(ref) if ref.format == "zarr" else self.read_json(ref)
        except ArtifactError as exc:
            log.warning("%s/%s failed verification: %s", kind, key[:12], exc)
            return False
        return True

    # --- write ----------------------------------------------------------------------------------------
    def write(self, kind: str, key: str, arrays: Arrays, attrs: dict | None = None,
              summary: dict | None = None) -> ArtifactRef:
        """Publish arrays + JSON attrs as ``kind/key`` atomically; a complete existing one is kept as is.

        Args:
            arrays: name -> numpy array (any numeric/bool dtype, any shape); names ``[A-Za-z0-9_.-]+``.
            attrs: JSON-serialisable metadata returned by ``read``.
            summary: small extra facts (counts, scores) copied into the ref.
        """
        existing = self.get(kind, key)
        if existing is not None:
            return existing
        final = self._path(kind, key, "zarr")
        arrays = check_arrays(kind, arrays)
        attrs = dict(attrs or {})
        check_json(kind, attrs)
        checks = {name: array_digest(a) for name, a in arrays.items()}
        summ = {"arrays": {n: {"shape": list(a.shape), "dtype": a.dtype.str} for n, a in arrays.items()},
                **(summary or {})}
        check_json(kind, summ)
        if self.fs.exists(final):  # a leftover without marker (crash on an object store)
            self.fs.quarantine(final, "incomplete artifact found before rewrite")
        target = (self.fs.join(kind, key[:2], f".tmp-{key}-{uuid.uuid4().hex[:8]}.zarr")
                  if self.fs.is_local else final)
        marker = {"format": FORMAT, "kind": kind, "key": key, "checksums": checks, "summary": summ,
                  "written_at": time.time()}
        from zarr.codecs import ZstdCodec

        try:
            group = self.fs.open_group(target, mode="w")
            for name, a in arrays.items():
                group.create_array(name, data=a, chunks=chunks_for(a.shape, a.dtype.itemsize),
                                   compressors=ZstdCodec(level=3))
            group.attrs.update({**attrs, "_rigor": {"kind": kind, "key": key, "checksums": checks}})
            self.fs.write_text(f"{target}/{MARKER}", json.dumps(marker))  # LAST: publishes on object stores
        except BaseException:
            self.fs.remove(target)
            raise
        if self.fs.is_local and not self.fs.publish(target, final):
            log.debug("%s/%s was published by another writer meanwhile", kind, key[:12])
        return ArtifactRef(kind=kind, key=key, url=self.fs.url(final), format="zarr", summary=summ)

    def write_json(self, kind: str, key: str, obj: dict, summary: dict | None = None) -> ArtifactRef:
        """Publish a small JSON object as ``kind/key`` (one file, checksum inside, atomic replace)."""
        existing = self.get(kind, key)
        if existing is not None:
            return existing
        path = self._path(kind, key, "json")
        check_json(kind, obj)
        body = canonical_json(obj)
        doc = {"format": FORMAT, "kind": kind, "key": key, "sha256": hashlib.sha256(body.encode()).hexdigest(),
               "summary": dict(summary or {}), "data": obj}
        self.fs.write_text(path, canonical_json(doc))
        return ArtifactRef(kind=kind, key=key, url=self.fs.url(path), format="json", summary=doc["summary"])

    # --- read -----------------------------------------------------------------------------------------
    def read(self, ref: ArtifactRef, verify: bool = True) -> tuple[Arrays, dict]:
        """Arrays and attrs of a zarr artifact; verifies every checksum unless ``verify=False``.

        Raises:
            ArtifactError: missing, half-written, undecodable or not matching its checksums. The
                artifact is quarantined first, so the next ``get`` returns None and it is recomputed.
        """
        path = self._path(ref.kind, ref.key, "zarr")
        try:
            return self._read_group(path, verify)
        except FileNotFoundError as exc:
            self.fs.quarantine(path, "incomplete")
            raise ArtifactError(f"artifact {ref.kind}/{ref.key[:12]} is missing or incomplete at "
                                f"{self.fs.url(path)}; recompute it") from exc
        except Exception as exc:
            self.fs.quarantine(path, str(exc))
            raise ArtifactError(f"artifact {ref.kind}/{ref.key[:12]} at {self.fs.url(path)} is corrupted "
                                f"({exc}); it was quarantined, recompute it") from exc

    def _read_group(self, path: str, verify: bool) -> tuple[Arrays, dict]:
        marker = self.fs.read_json(f"{path}/{MARKER}")
        group = self.fs.open_group(path, mode="r")
        attrs = dict(group.attrs)
        checks = attrs.pop("_rigor", {}).get("checksums")
        if checks != marker.get("checksums"):
            raise ValueError("checksums in the group and in its completion marker differ")
        arrays = {}
        for name, digest in checks.items():
            arrays[name] = np.asarray(group[name][...])
            if verify and array_digest(arrays[name]) != digest:
                raise ValueError(f"array {name!r} does not match its sha256")
        return arrays, attrs

    def read_json(self, ref: ArtifactRef) -> dict:
        """The object of a JSON artifact, checksum verified (bad ones are quarantined, then raise)."""
        path = self._path(ref.kind, ref.key, "json")
        try:
            doc = self.fs.read_json(path)
            data = doc["data"]
            if hashlib.sha256(canonical_json(data).encode()).hexdigest() != doc["sha256"]:
                raise ValueError("content does not match its sha256")
        except FileNotFoundError as exc:
            raise ArtifactError(f"JSON artifact {ref.kind}/{ref.key[:12]} is missing; recompute it") from exc
        except Exception as exc:
            self.fs.quarantine(path, str(exc))
            raise ArtifactError(f"JSON artifact {ref.kind}/{ref.key[:12]} is corrupted ({exc}); "
                                "it was quarantined, recompute it") from exc
        return data

    # --- locking and the compute-once protocol --------------------------------------------------------
    @contextmanager
    def lock(self, key: str, timeout_s: float = 3600.0, *, ttl_s: float = 120.0) -> Iterator[dict]:
        """Exclusive lock on one unit key across threads and processes: ``flock`` on a local store, a lease
        object on a remote one (conditional writes where the server honours them; rigor.io.store_lease).

        Raises:
            LockTimeoutError: still held by someone else after ``timeout_s``.
        """
        path = self.fs.join(".locks", f"{key}.lock")
        if self.fs.is_local:
            ctx = local_lock(path, timeout_s)
        elif (cas := self.fs.conditional()) is not None:
            ctx = cas_lease(cas, self.fs.url(path), path, timeout_s, ttl_s)
        else:
            ctx = settle_lease(self.fs, path, timeout_s, ttl_s)
        with ctx as owner:
            yield owner

    def compute_or_reuse(self, kind: str, key: str,
                         fn: Callable[[], tuple[Arrays, dict, dict | None]], *, verify: bool = True,
                         lock_timeout_s: float = 3600.0) -> tuple[ArtifactRef, bool]:
        """Return the artifact ``kind/key``, computing it with ``fn`` only if it is not there and valid.

        get -> verify -> else lock -> re-check -> ``fn()`` -> write. ``fn`` returns
        ``(arrays, attrs, summary)`` (summary may be None). Returns ``(ref, executed)``.
        """
        if self.is_valid(kind, key, full=verify):
            return self.get(kind, key), False  # type: ignore[return-value]
        with self.lock(key, lock_timeout_s):
            if self.is_valid(kind, key, full=verify):  # another worker finished it while we waited
                return self.get(kind, key), False  # type: ignore[return-value]
            arrays, attrs, summary = fn()
            return self.write(kind, key, arrays, attrs, summary), True

    def compute_or_reuse_json(self, kind: str, key: str, fn: Callable[[], dict], *,
                              lock_timeout_s: float = 3600.0) -> tuple[ArtifactRef, bool]:
        """Like ``compute_or_reuse`` for a small JSON result: ``fn() -> dict``."""
        if self.is_valid(kind, key):
            return self.get(kind, key), False  # type: ignore[return-value]
        with self.lock(key, lock_timeout_s):
            if self.is_valid(kind, key):
                return self.get(kind, key), False  # type: ignore[return-value]
            return self.write_json(kind, key, fn()), True

