"""Lease locks on a remote store: an object ``<root>/.locks/<key>.lock`` holding its owner's token and an
expiry that a heartbeat thread renews every ``ttl_s / 3`` while the holder works.

With conditional writes (:mod:`rigor.io.store_cas`: S3 and servers honouring its API) every change of the
lease is a compare-and-swap that the server decides:

* acquire: create the object if absent (``If-None-Match: *``). When it exists and its expiry has passed
  (its holder died), replace exactly the version that was read (``If-Match``: its ETag);
* renew: replace our own version (``If-Match``). Failing means the lease expired and was taken over: the
  holder logs a warning (its result is still correct, only no longer exclusive);
* release: delete our own version (``If-Match``),

so two workers can never both hold one live lease.

Without them (``memory://``, servers that ignore the headers) acquiring is "write, wait ``SETTLE_S``, read
back", which is not a compare-and-swap: two workers racing inside that window may both compute the unit.
That is harmless (writes are content-keyed and idempotent), only wasted work. In both cases a holder that
dies blocks the others for at most ``ttl_s``.
"""
from __future__ import annotations

import contextlib
import json
import logging
import threading
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING

from rigor.io.store_lock import POLL_S, LockTimeoutError, owner_record

if TYPE_CHECKING:
    from rigor.io.store_cas import S3Conditional
    from rigor.io.store_fs import StoreFS

log = logging.getLogger(__name__)

SETTLE_S = 0.2
MAX_POLL_S = 1.0  # waiting for a held lease: polls back off from POLL_S to this


def _body(owner: dict, ttl_s: float) -> bytes:
    return json.dumps({**owner, "expires_at": time.time() + ttl_s}).encode()


def _timeout(url: str, timeout_s: float, ttl_s: float) -> LockTimeoutError:
    return LockTimeoutError(f"lease {url} still held after {timeout_s:.0f} s; it expires by itself {ttl_s:.0f} s "
                            "after its holder stops renewing it: raise the timeout or check for a hung worker")


@contextlib.contextmanager
def _heartbeat(renew, args: tuple, release) -> Iterator[None]:
    """Run ``renew(*args, stop)`` in a daemon thread while the body runs; then stop it and ``release()``
    (its errors ignored: an unreleased lease expires by itself)."""
    stop = threading.Event()
    beat = threading.Thread(target=renew, args=(*args, stop), daemon=True)
    beat.start()
    try:
        yield
    finally:
        stop.set()
        beat.join(timeout=5)
        with contextlib.suppress(Exception):
            release()


@contextlib.contextmanager
def cas_lease(cas: S3Conditional, url: str, path: str, timeout_s: float, ttl_s: float) -> Iterator[dict]:
    """Hold the lease object ``path`` through conditional writes (module docstring); ``url`` names it."""
    owner = owner_record()
    deadline, wait = time.monotonic() + timeout_s, POLL_S
    while (etag := _try_cas(cas, path, owner, ttl_s)) is None:
        if time.monotonic() > deadline:
            raise _timeout(url, timeout_s, ttl_s)
        time.sleep(wait)
        wait = min(MAX_POLL_S, 2 * wait)
    held = [etag]
    with _heartbeat(_renew_cas, (cas, url, path, owner, ttl_s, held), lambda: cas.delete(path, held[0])):
        yield owner


def _try_cas(cas: S3Conditional, path: str, owner: dict, ttl_s: float) -> str | None:
    """One attempt: the lease's new ETag when we hold it now, else None."""
    etag = cas.create(path, _body(owner, ttl_s))
    if etag is not None:
        return etag
    current = cas.read(path)
    if current is None:  # released in between
        return cas.create(path, _body(owner, ttl_s))
    data, seen = current
    try:
        doc = json.loads(data)
    except ValueError:
        doc = {}  # unreadable lease: treat as expired, the If-Match replace still decides who wins
    if float(doc.get("expires_at", 0)) > time.time():
        return None
    etag = cas.replace(path, _body(owner, ttl_s), seen)
    if etag is not None:
        log.warning("took over the expired lease %s of %s (pid %s)", path, doc.get("host"), doc.get("pid"))
    return etag


def _renew_cas(cas: S3Conditional, url: str, path: str, owner: dict, ttl_s: float, held: list[str],
               stop: threading.Event) -> None:
    while not stop.wait(ttl_s / 3):
        try:
            etag = cas.replace(path, _body(owner, ttl_s), held[0])
        except Exception as exc:  # a network error: try again at the next beat, the lease is still ours
            log.debug("renewing lease %s failed: %s", url, exc)
            continue
        if etag is None:
            log.warning("lease %s expired and was taken over by another worker; this unit may be computed "
                        "twice (correct, wasted work): raise ttl_s if the store is slow", url)
            return
        held[0] = etag


@contextlib.contextmanager
def settle_lease(fs: StoreFS, path: str, timeout_s: float, ttl_s: float) -> Iterator[dict]:
    """Hold a lease object at ``path`` without conditional writes (write, wait, read back; see above)."""
    owner = owner_record()
    deadline = time.monotonic() + timeout_s
    while not _try_settle(fs, path, owner, ttl_s):
        if time.monotonic() > deadline:
            raise _timeout(fs.url(path), timeout_s, ttl_s)
        time.sleep(max(POLL_S, min(MAX_POLL_S, ttl_s / 10)))
    def release():
        if _read_lease(fs, path).get("token") == owner["token"]:
            fs.remove(path)

    with _heartbeat(_renew_settle, (fs, path, owner, ttl_s), release):
        yield owner


def _read_lease(fs: StoreFS, path: str) -> dict:
    try:
        return fs.read_json(path)
    except (FileNotFoundError, ValueError, OSError):
        return {}


def _try_settle(fs: StoreFS, path: str, owner: dict, ttl_s: float) -> bool:
    held = _read_lease(fs, path)
    if held and held.get("token") != owner["token"] and held.get("expires_at", 0) > time.time():
        return False
    fs.write_text(path, _body(owner, ttl_s).decode())
    time.sleep(SETTLE_S)  # let a concurrent writer's PUT land, then see who won
    return _read_lease(fs, path).get("token") == owner["token"]


def _renew_settle(fs: StoreFS, path: str, owner: dict, ttl_s: float, stop: threading.Event) -> None:
    while not stop.wait(ttl_s / 3):
        with contextlib.suppress(Exception):
            fs.write_text(path, _body(owner, ttl_s).decode())
