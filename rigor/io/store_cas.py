"""Conditional writes of one small object on an object store: create if absent, replace or delete if unchanged.

S3, and servers that follow its API, decide these on the server and atomically: ``PutObject`` with
``If-None-Match: *`` creates the object only while the key is absent, ``If-Match: <ETag>`` replaces it
(``DeleteObject`` with ``If-Match``: deletes it) only while it still has that ETag. The loser gets 412
PreconditionFailed, or 409 ConditionalRequestConflict while another conditional write of the key is in
flight. The lease locks of :mod:`rigor.io.store_lease` are built on these three calls, so two workers can
never both hold one lease. They go through s3fs (``pipe_file(mode="create")``, ``pipe_file(IfMatch=...)``,
``call_s3("delete_object", IfMatch=...)``; botocore >= 1.35.20).

A server that ignores the headers (some older S3-compatible servers) would let every writer win, so each
store probes once before its first lock (:func:`conditional_writes`: create, replace and delete one object
with wrong and right conditions).
:func:`conditional_writes` returns None when the probe fails or the store's driver is not s3fs, and the
caller falls back (and says so).
"""
from __future__ import annotations

import contextlib
import logging
import uuid
from typing import Any

log = logging.getLogger(__name__)

LOST_CODES = ("PreconditionFailed", "ConditionalRequestConflict")  # the condition did not hold / in flight


_LOST = object()


def _unless_lost(call, absent: type[OSError]) -> Any:
    """``call()``'s result, or ``_LOST`` when its condition did not hold (``absent``, or a lost-condition code)."""
    try:
        return call()
    except absent:
        return _LOST
    except OSError as exc:
        if _lost(exc):
            return _LOST
        raise


class S3Conditional:
    """Compare-and-swap on single objects of an s3fs filesystem; paths are ``bucket/key`` as s3fs uses them."""

    def __init__(self, fs: Any) -> None:
        self.fs = fs

    def create(self, path: str, data: bytes) -> str | None:
        """Write ``data`` to ``path`` only if no object is there: the new ETag, or None when one exists."""
        out = _unless_lost(lambda: self.fs.pipe_file(path, data, mode="create"), FileExistsError)
        return None if out is _LOST else _etag(out)

    def replace(self, path: str, data: bytes, etag: str) -> str | None:
        """Overwrite ``path`` only while it still has ``etag``: the new ETag, or None (changed or gone)."""
        out = _unless_lost(lambda: self.fs.pipe_file(path, data, IfMatch=etag), FileNotFoundError)
        return None if out is _LOST else _etag(out)

    def delete(self, path: str, etag: str) -> bool:
        """Delete ``path`` only while it still has ``etag``; False when it changed or is gone."""
        bucket, key, _ = self.fs.split_path(path)
        try:
            self.fs.call_s3("delete_object", Bucket=bucket, Key=key, IfMatch=etag)
        except FileNotFoundError:
            return False
        except OSError as exc:
            if _lost(exc):
                return False
            raise
        finally:
            self.fs.invalidate_cache(path)
        return True

    def read(self, path: str) -> tuple[bytes, str] | None:
        """The object's bytes and an ETag, None when absent.

        The ETag is read first: when the object changes in between, the bytes are newer than the ETag, so a
        ``replace(path, ..., etag)`` decided on them fails instead of overwriting a version never seen.
        """
        try:
            etag = self.fs.info(path)["ETag"]
            return self.fs.cat_file(path), etag
        except FileNotFoundError:
            return None


def _etag(response: Any) -> str:
    etag = response.get("ETag") if isinstance(response, dict) else None
    if not etag:
        raise OSError("the object store's PutObject answer carries no ETag; conditional writes need one")
    return etag


def _lost(exc: BaseException) -> bool:
    """True when s3fs's OSError stands for a failed precondition (412) or a conflicting write (409)."""
    response = getattr(exc.__cause__, "response", None) or {}
    code = response.get("Error", {}).get("Code")
    status = response.get("ResponseMetadata", {}).get("HTTPStatusCode")
    return code in LOST_CODES or status in (409, 412)


def conditional_writes(fs: Any, probe_dir: str, url: str) -> S3Conditional | None:
    """The store's conditional writes when its server honours them, else None (after a warning for S3).

    Probes under ``probe_dir`` (the store's ``.locks``) with one object: a second create, a replace and a
    delete with a wrong ETag must fail, the same with the right ETag succeed. Six requests, once per store.
    """
    if "s3" not in _protocols(fs):
        log.info("store %s: no conditional writes on this filesystem; leases are write, wait, read back", url)
        return None
    cas, path = S3Conditional(fs), f"{probe_dir}/.probe-{uuid.uuid4().hex}"
    try:
        failed = _probe(cas, path)
    except OSError as exc:
        if getattr(exc.__cause__, "response", None) is None:
            raise  # no answer from the server (network, endpoint): not a verdict on its conditional writes
        failed = f"the server refused a conditional request ({exc})"
    finally:
        with contextlib.suppress(Exception):  # best effort: a leftover probe object is a few bytes
            fs.rm_file(path)
    if failed:
        log.warning("store %s: the server does not honour conditional writes (probe: %s): locks fall back to "
                    "write-wait-read leases, so two workers may both compute one unit (the result stays "
                    "correct, the work is wasted)", url, failed)
        return None
    return cas


def _probe(cas: S3Conditional, path: str) -> str | None:
    """What misbehaved, or None when every conditional call answered as S3 specifies."""
    wrong = '"00000000000000000000000000000000"'
    first = cas.create(path, b"probe")
    if first is None or cas.create(path, b"again") is not None:
        return "a second PutObject with If-None-Match: * succeeded"
    if cas.replace(path, b"x", wrong) is not None:
        return "PutObject with a wrong If-Match succeeded"
    second = cas.replace(path, b"y", first)
    if second is None:
        return "PutObject with the right If-Match failed"
    if cas.delete(path, wrong) or not cas.delete(path, second):
        return "DeleteObject does not follow If-Match"
    return None


def _protocols(fs: Any) -> tuple[str, ...]:
    proto = getattr(fs, "protocol", ())
    return (proto,) if isinstance(proto, str) else tuple(proto)
