"""Exclusive per-unit locks, so that two workers never compute the same stage unit at once.

Local stores use ``fcntl.flock`` on ``<root>/.locks/<key>.lock``: the kernel drops the lock when its
holder dies (no stale locks after a crash or ``kill -9``), and two threads of one process exclude each other
because each acquisition opens its own file description. Lock files are left in place (unlinking a flock
file races with a waiter holding the old inode); they are a few hundred bytes each.

Remote stores (object stores have no locks) use a lease object ``<root>/.locks/<key>.lock`` holding an
owner token and an expiry that a heartbeat thread renews. Limits: acquiring is "write, wait, read back",
which is not a true compare-and-swap, so two workers racing inside the same ~0.2 s window may both compute
the unit. That is harmless (writes are content-keyed and idempotent), only wasted work; a holder that dies
blocks others for at most ``ttl_s``.
"""
from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import threading
import time
import uuid
from collections.abc import Iterator
from typing import TYPE_CHECKING

from rigor.errors import ArtifactError

if TYPE_CHECKING:
    from rigor.io.store_fs import StoreFS

POLL_S = 0.05
SETTLE_S = 0.2


class LockTimeoutError(ArtifactError):
    """Another worker held the unit's lock for longer than the timeout."""


def _owner() -> dict:
    return {"host": socket.gethostname(), "pid": os.getpid(), "token": uuid.uuid4().hex,
            "created_at": time.time()}


@contextlib.contextmanager
def local_lock(path: str, timeout_s: float) -> Iterator[dict]:
    """Hold ``flock(LOCK_EX)`` on ``path`` for the ``with`` body; raise LockTimeoutError after ``timeout_s``."""
    os.makedirs(os.path.dirname(path), exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    deadline = time.monotonic() + timeout_s
    try:
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise LockTimeoutError(f"lock {path} still held after {timeout_s:.0f} s "
                                           f"(holder: {_describe(path)}); raise the timeout or "
                                           "check for a hung worker") from None
                time.sleep(POLL_S)
        owner = _owner()
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(owner).encode(), 0)  # for humans only: the flock is the lock
        yield owner
    finally:
        with contextlib.suppress(OSError):
            fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


def _describe(path: str) -> str:
    try:
        with open(path) as f:
            return f.read(300) or "unknown"
    except OSError:
        return "unknown"


@contextlib.contextmanager
def lease_lock(fs: StoreFS, path: str, timeout_s: float, ttl_s: float) -> Iterator[dict]:
    """Hold a lease object at ``path`` on a remote store (see the module docstring for its limits)."""
    owner = _owner()
    deadline = time.monotonic() + timeout_s
    while not _try_lease(fs, path, owner, ttl_s):
        if time.monotonic() > deadline:
            raise LockTimeoutError(f"lease {fs.url(path)} still held after {timeout_s:.0f} s; "
                                   f"it expires by itself {ttl_s:.0f} s after its holder stops renewing it")
        time.sleep(max(POLL_S, min(1.0, ttl_s / 10)))
    stop = threading.Event()
    beat = threading.Thread(target=_renew, args=(fs, path, owner, ttl_s, stop), daemon=True)
    beat.start()
    try:
        yield owner
    finally:
        stop.set()
        beat.join(timeout=5)
        with contextlib.suppress(Exception):
            if _read_lease(fs, path).get("token") == owner["token"]:
                fs.remove(path)


def _read_lease(fs: StoreFS, path: str) -> dict:
    try:
        return fs.read_json(path)
    except (FileNotFoundError, ValueError, OSError):
        return {}


def _try_lease(fs: StoreFS, path: str, owner: dict, ttl_s: float) -> bool:
    held = _read_lease(fs, path)
    if held and held.get("token") != owner["token"] and held.get("expires_at", 0) > time.time():
        return False
    fs.write_text(path, json.dumps({**owner, "expires_at": time.time() + ttl_s}))
    time.sleep(SETTLE_S)  # let a concurrent writer's PUT land, then see who won
    return _read_lease(fs, path).get("token") == owner["token"]


def _renew(fs: StoreFS, path: str, owner: dict, ttl_s: float, stop: threading.Event) -> None:
    while not stop.wait(ttl_s / 3):
        with contextlib.suppress(Exception):
            fs.write_text(path, json.dumps({**owner, "expires_at": time.time() + ttl_s}))
