"""Exclusive per-unit locks, so that two workers never compute the same stage unit at once.

Local stores use ``fcntl.flock`` on ``<root>/.locks/<key>.lock``: the kernel drops the lock when its
holder dies (no stale locks after a crash or ``kill -9``), and two threads of one process exclude each other
because each acquisition opens its own file description. Lock files are left in place (unlinking a flock
file races with a waiter holding the old inode); they are a few hundred bytes each.

Remote stores have no flock: they hold a lease object instead (rigor.io.store_lease; with conditional
writes on S3 a true compare-and-swap).
"""
from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import time
import uuid
from collections.abc import Iterator

from rigor.errors import ArtifactError

POLL_S = 0.05


class LockTimeoutError(ArtifactError):
    """Another worker held the unit's lock for longer than the timeout."""


def owner_record() -> dict:
    """Who holds a lock: host, pid, a fresh token, the time (JSON)."""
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
        owner = owner_record()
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
